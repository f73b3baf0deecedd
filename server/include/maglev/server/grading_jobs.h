// The grading job runner (issue 7; docs/grading.md "Grading jobs"): one worker thread, off the
// network threads, takes the queued grading jobs of the store (CourseStore) in id order and
// runs each with grading::grade_batch (threads = the cores), keeping the job's done/total in
// memory as it goes and in the store at least every 10 % and at the end, and storing each
// submission's grade (or refusal). The queue is the store itself: a job queued while no runner
// runs, or left running by a stopped server, is run by the next start() (nothing is lost).
#pragma once

#include "maglev/server/course_store.h"
#include "maglev/server/store.h"

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

namespace maglev::server {

class GradingJobs {
 public:
  // threads: for grade_batch (0: one per core). log: one line per job failure and re-queue.
  explicit GradingJobs(Store& store, unsigned threads = 0, std::function<void(const std::string&)> log = {});
  // Stops the worker: a job being graded is abandoned and stays "running" in the store, so the
  // next start() queues it again.
  ~GradingJobs();
  GradingJobs(const GradingJobs&) = delete;
  GradingJobs& operator=(const GradingJobs&) = delete;

  // The server the runner claims jobs for (cluster.h); empty (tests): none.
  void set_server_id(std::string id) { server_id_ = std::move(id); }
  // Queues the jobs a stopped server left running again, and starts the worker. Returns how
  // many were re-queued.
  int start();
  // Wakes the worker: a job was queued (the worker also looks every second by itself).
  void notify();
  // Called on the worker's thread after each grade is stored (the LMS's score outbox listens).
  // Set before start().
  void on_graded(std::function<void(std::int64_t assignment_id, std::int64_t student_id)> listener) {
    on_graded_ = std::move(listener);
  }

  struct Progress {
    std::int64_t done = 0, total = 0;
  };
  // The live progress of the job being graded (fresher than the store's), if it is that job.
  std::optional<Progress> live_progress(std::int64_t job_id) const;
  // Waits until no job is queued or running; false on timeout. For tests and shutdown.
  bool wait_idle(std::chrono::milliseconds timeout);

 private:
  void worker();
  void run_job(const JobRecord& job);

  Store& store_;
  std::string server_id_;
  unsigned threads_;
  std::function<void(const std::string&)> log_;
  std::function<void(std::int64_t, std::int64_t)> on_graded_;
  mutable std::mutex mutex_;
  std::condition_variable wake_, idle_;
  bool stop_ = false;
  bool busy_ = false;
  bool pending_ = false;
  std::int64_t current_job_ = 0;
  Progress current_;
  std::thread thread_;
};

}  // namespace maglev::server
