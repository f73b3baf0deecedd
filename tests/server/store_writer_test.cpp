// The store writer (store_writer.h) on its own: writes in order, retries a failing write up to
// three times in order, gives up a chunk and tells its owner, skips the run's later chunks but
// still writes its finish, and counts the backlog.
#include "lab_client.h"

#include "maglev/server/store_writer.h"

#include "postgresql.h"

#include <gtest/gtest.h>

#include <atomic>
#include <mutex>
#include <vector>

using namespace maglev::server;

namespace {

struct Writes {
  std::mutex mutex;
  std::vector<std::string> done;
  void add(std::string what) {
    std::lock_guard lock(mutex);
    done.push_back(std::move(what));
  }
};

StoreWriter::Job job(StoreWriter::Job::Kind kind, std::int64_t run, std::function<void(Store&)> f, std::size_t bytes = 10) {
  StoreWriter::Job j;
  j.kind = kind;
  j.run_id = run;
  j.run = std::move(f);
  j.bytes = bytes;
  return j;
}

// The store tests here run on both engines (SQLite in memory, PostgreSQL on the test cluster).
class StoreWriting : public ::testing::TestWithParam<lab_test::Engine> {};
INSTANTIATE_TEST_SUITE_P(Engines, StoreWriting, ::testing::Values(lab_test::Engine::sqlite, lab_test::Engine::postgresql),
                         lab_test::engine_name);

TEST_P(StoreWriting, WritesInOrderAndRetriesAFailingWriteBeforeTheNext) {
  lab_test::EngineDatabase database(GetParam(), ":memory:");
  auto store = open_store(database.database(), lab_test::migrations_dir());
  ServerMetrics metrics;
  StoreWriter writer(*store, metrics, 0);
  Writes w;
  std::atomic<int> failures{0};
  writer.enqueue(job(StoreWriter::Job::Kind::chunk, 1, [&](Store&) {
    if (failures.fetch_add(1) < 2) throw StoreError("disk busy");   // fails twice, then works
    w.add("chunk 0");
  }));
  // Like the store's continuity check of a trace: chunk 1 fails until chunk 0 is there.
  writer.enqueue(job(StoreWriter::Job::Kind::chunk, 1, [&](Store&) {
    {
      std::lock_guard lock(w.mutex);
      if (w.done.empty()) throw StoreError("chunk 1 before chunk 0");
    }
    w.add("chunk 1");
  }));
  writer.drain();
  EXPECT_EQ(w.done, (std::vector<std::string>{"chunk 0", "chunk 1"}));
  EXPECT_EQ(failures.load(), 3);
  EXPECT_EQ(writer.backlog_bytes(), 0);
  EXPECT_GE(metrics.store_retries.load(), 2);
  EXPECT_EQ(metrics.store_errors.load(), 0);
}

TEST_P(StoreWriting, AChunkThatCannotBeStoredIsReportedAndTheRunsLaterChunksSkipped) {
  lab_test::EngineDatabase database(GetParam(), ":memory:");
  auto store = open_store(database.database(), lab_test::migrations_dir());
  ServerMetrics metrics;
  StoreWriter writer(*store, metrics, 0);
  Writes w;
  std::string lost_error;
  std::int64_t lost_at = -1;
  auto broken = job(StoreWriter::Job::Kind::chunk, 7, [&](Store&) { throw StoreError("disk full"); });
  broken.first_sample = 500;
  broken.on_lost = [&](const std::string& error, std::int64_t first) {
    lost_error = error;
    lost_at = first;
  };
  writer.enqueue(std::move(broken));
  writer.drain();
  writer.enqueue(job(StoreWriter::Job::Kind::chunk, 7, [&](Store&) { w.add("run 7 chunk 1"); }));
  writer.enqueue(job(StoreWriter::Job::Kind::progress, 7, [&](Store&) { w.add("run 7 progress"); }));
  writer.enqueue(job(StoreWriter::Job::Kind::chunk, 8, [&](Store&) { w.add("run 8 chunk 0"); }));
  writer.enqueue(job(StoreWriter::Job::Kind::finish, 7, [&](Store&) { w.add("run 7 finish"); }));
  writer.drain();
  EXPECT_EQ(lost_error, "disk full");
  EXPECT_EQ(lost_at, 500);
  EXPECT_EQ(metrics.store_errors.load(), 1);
  EXPECT_EQ(w.done, (std::vector<std::string>{"run 8 chunk 0", "run 7 finish"}));
}

TEST_P(StoreWriting, TheBacklogCountsQueuedBytesAndStopWritesWhatIsQueued) {
  lab_test::EngineDatabase database(GetParam(), ":memory:");
  auto store = open_store(database.database(), lab_test::migrations_dir());
  ServerMetrics metrics;
  Writes w;
  std::mutex gate;
  std::unique_lock hold(gate);
  {
    StoreWriter writer(*store, metrics, 0);
    writer.enqueue(job(StoreWriter::Job::Kind::other, 1, [&](Store&) { std::lock_guard g(gate); w.add("first"); }, 1000));
    writer.enqueue(job(StoreWriter::Job::Kind::other, 1, [&](Store&) { w.add("second"); }, 24));
    // The first write waits at the gate: both are still counted in the backlog.
    EXPECT_EQ(writer.backlog_bytes(), 1024);
    hold.unlock();
    writer.stop();
    EXPECT_EQ(writer.backlog_bytes(), 0);
  }
  EXPECT_EQ(w.done, (std::vector<std::string>{"first", "second"}));
}

}  // namespace
