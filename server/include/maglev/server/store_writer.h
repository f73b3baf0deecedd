// The store writer: one thread that takes the live sessions' writes (trace chunks, progress,
// changes, finishes) off their loops and writes each round of them to the store in one
// transaction (Store::write_batch, a savepoint per job). A write that fails is tried again, in
// order, up to three times; a trace chunk that cannot be stored is lost to the store, its
// owner is told (on_lost), and the run's later chunks and progress are skipped so that no
// trace has a hole. The bytes waiting are the backlog that admission checks against
// store_queue_high_water_bytes (docs/storage.md).
#pragma once

#include "maglev/server/server_metrics.h"
#include "maglev/server/store.h"

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <set>
#include <string>
#include <thread>

namespace maglev::server {

class StoreWriter {
 public:
  static constexpr int kWriteAttempts = 3;

  struct Job {
    enum class Kind { chunk, progress, change, finish, other };
    Kind kind = Kind::other;
    std::int64_t run_id = 0;
    std::function<void(Store&)> run;
    std::size_t bytes = 0;             // the backlog's measure
    std::int64_t first_sample = 0;     // a chunk's
    // A chunk given up after kWriteAttempts: called on the writer thread with the last error.
    std::function<void(const std::string& error, std::int64_t first_sample)> on_lost;
    // Called on the writer thread once the job's writes are committed (never for a job that
    // failed or was skipped): a rig station's upload is acknowledged here (station_hub.h).
    std::function<void()> on_stored;
    // Called on the writer thread when the job was given up or skipped (a broken run's chunk):
    // nothing of it is stored.
    std::function<void()> on_failed;
    int attempts = 0;
  };

  // Starts the thread (named mlab-writer, at nice `writer_nice` when > 0).
  StoreWriter(Store& store, ServerMetrics& metrics, int writer_nice);
  ~StoreWriter();   // stop()
  StoreWriter(const StoreWriter&) = delete;
  StoreWriter& operator=(const StoreWriter&) = delete;

  void enqueue(Job job);
  // Blocks until every queued job is done.
  void drain();
  // Writes what is queued, then ends the thread. Idempotent.
  void stop();
  std::int64_t backlog_bytes() const { return queue_bytes_.load(); }

 private:
  void loop();
  void give_up(Job& job, const std::string& error);

  Store& store_;
  ServerMetrics& metrics_;
  int writer_nice_;
  std::mutex mutex_;
  std::condition_variable queue_cv_, drained_cv_;
  std::deque<Job> queue_;
  std::atomic<std::int64_t> queue_bytes_{0};
  std::set<std::int64_t> broken_runs_;   // runs whose trace lost a chunk: their later chunks are skipped
  bool busy_ = false;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace maglev::server
