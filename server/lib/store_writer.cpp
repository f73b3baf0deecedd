// The store writer thread (see store_writer.h).
#include "maglev/server/store_writer.h"

#include "maglev/config/json_text.h"
#include "thread_name.h"

#include <sys/resource.h>
#include <unistd.h>

#include <cstdio>
#include <vector>

namespace maglev::server {

StoreWriter::StoreWriter(Store& store, ServerMetrics& metrics, int writer_nice)
    : store_(store), metrics_(metrics), writer_nice_(writer_nice), thread_([this] { loop(); }) {}

StoreWriter::~StoreWriter() { stop(); }

void StoreWriter::enqueue(Job job) {
  {
    std::lock_guard lock(mutex_);
    queue_bytes_ += static_cast<std::int64_t>(job.bytes);
    metrics_.store_queue_bytes = queue_bytes_.load();
    queue_.push_back(std::move(job));
    ++metrics_.store_queue;
  }
  queue_cv_.notify_one();
}

void StoreWriter::drain() {
  std::unique_lock lock(mutex_);
  drained_cv_.wait(lock, [&] { return queue_.empty() && !busy_; });
}

void StoreWriter::stop() {
  {
    std::lock_guard lock(mutex_);
    if (stop_) return;
    stop_ = true;
  }
  queue_cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

// A job that failed kWriteAttempts times: its data is lost to the store. A trace chunk's loss
// is reported to its owner (a trace with a hole is never written); the run's later chunks are
// skipped, its finish still written.
void StoreWriter::give_up(Job& job, const std::string& error) {
  ++metrics_.store_errors;
  std::fprintf(stderr, "maglev-lab: storage error, given up after %d tries (run %lld): %s\n", job.attempts,
               static_cast<long long>(job.run_id), config::excerpt(error, 400).c_str());
  if (job.on_failed) job.on_failed();
  if (job.kind != Job::Kind::chunk) return;
  {
    std::lock_guard lock(mutex_);
    broken_runs_.insert(job.run_id);
  }
  if (job.on_lost) job.on_lost(error, job.first_sample);
}

void StoreWriter::loop() {
  name_this_thread("mlab-writer");
  // The writer has half a second of slack (flushes are half a second apart, a crash may lose
  // at most a second), the loops and the network threads have a millisecond: writer_nice > 0
  // makes it yield to them on a busy machine, at the price of falling behind sooner when other
  // programs load it (docs/server.md).
  if (writer_nice_ > 0) setpriority(PRIO_PROCESS, static_cast<id_t>(gettid()), writer_nice_);
  // Everything queued goes to the store in one transaction (Store::write_batch): a round of
  // flushes of 500 sessions is one commit, not a thousand.
  constexpr size_t kMaxBatch = 1024;
  std::vector<Job> batch, skipped;
  std::vector<Store::WriteJob> calls;
  std::vector<std::string> errors;
  std::unique_lock lock(mutex_);
  for (;;) {
    queue_cv_.wait(lock, [&] { return stop_ || !queue_.empty(); });
    if (queue_.empty() && stop_) return;
    batch.clear();
    std::int64_t batch_bytes = 0;
    while (!queue_.empty() && batch.size() < kMaxBatch) {
      Job job = std::move(queue_.front());
      queue_.pop_front();
      --metrics_.store_queue;
      batch_bytes += static_cast<std::int64_t>(job.bytes);
      // Later chunks and progress of a run that lost a chunk would fail the continuity check:
      // they are dropped (the session has been ended as a fault); its changes and finish stay.
      if ((job.kind == Job::Kind::chunk || job.kind == Job::Kind::progress) && broken_runs_.count(job.run_id)) {
        if (job.on_failed) skipped.push_back(std::move(job));
        continue;
      }
      batch.push_back(std::move(job));
    }
    busy_ = true;
    lock.unlock();
    for (auto& j : skipped) j.on_failed();
    skipped.clear();
    calls.clear();
    for (auto& j : batch) calls.push_back(j.run);
    errors.assign(batch.size(), std::string());
    try {
      store_.write_batch(calls, [&](size_t i, const std::exception& e) { errors[i] = e.what(); });
    } catch (const std::exception& e) {
      for (auto& err : errors) err = e.what();
    }
    // Failed jobs go back to the front of the queue, in their order (chunk n before n + 1), to be
    // tried again after a short pause; those that failed every try are given up.
    std::vector<Job> retry;
    bool any_failed = false;
    for (size_t i = 0; i < batch.size(); ++i) {
      if (errors[i].empty()) {
        if (batch[i].on_stored) batch[i].on_stored();
        continue;
      }
      any_failed = true;
      ++batch[i].attempts;
      if (batch[i].attempts < kWriteAttempts) {
        ++metrics_.store_retries;
        retry.push_back(std::move(batch[i]));
      } else {
        give_up(batch[i], errors[i]);
      }
    }
    if (any_failed) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    batch.clear();   // the jobs' chunks are freed here, not under the queue's lock
    calls.clear();
    lock.lock();
    std::int64_t retry_bytes = 0;
    for (auto it = retry.rbegin(); it != retry.rend(); ++it) {
      retry_bytes += static_cast<std::int64_t>(it->bytes);
      queue_.push_front(std::move(*it));
      ++metrics_.store_queue;
    }
    queue_bytes_ -= batch_bytes - retry_bytes;
    metrics_.store_queue_bytes = queue_bytes_.load();
    busy_ = false;
    if (queue_.empty()) drained_cv_.notify_all();
  }
}

}  // namespace maglev::server
