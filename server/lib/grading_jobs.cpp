// The grading job runner (grading_jobs.h).
#include "maglev/server/grading_jobs.h"
#include "maglev/server/wall_clock.h"

#include "maglev/grading/batch.h"
#include "maglev/server/course_store.h"
#include "thread_name.h"

#include <chrono>
#include <exception>
#include <vector>

namespace maglev::server {

using nlohmann::json;

namespace {

// Thrown from the progress callback to stop a batch when the runner stops.
struct Abandoned {};

}  // namespace

GradingJobs::GradingJobs(Store& store, unsigned threads, std::function<void(const std::string&)> log)
    : store_(store), threads_(threads), log_(std::move(log)) {}

GradingJobs::~GradingJobs() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

int GradingJobs::start() {
  const int n = store_.courses().requeue_running_jobs();
  if (n > 0 && log_) log_("queued " + std::to_string(n) + " grading job(s) left running by an earlier stop again");
  if (!thread_.joinable()) thread_ = std::thread([this] {
      name_this_thread("mlab-grading");
      worker();
    });
  return n;
}

void GradingJobs::notify() {
  {
    std::lock_guard lock(mutex_);
    pending_ = true;
  }
  wake_.notify_all();
}

std::optional<GradingJobs::Progress> GradingJobs::live_progress(std::int64_t job_id) const {
  std::lock_guard lock(mutex_);
  if (!busy_ || current_job_ != job_id) return std::nullopt;
  return current_;
}

bool GradingJobs::wait_idle(std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    bool busy;
    {
      std::lock_guard lock(mutex_);
      busy = busy_;
    }
    if (!busy && !store_.courses().next_queued_job()) {
      std::lock_guard lock(mutex_);
      if (!busy_) return true;
    }
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

void GradingJobs::worker() {
  for (;;) {
    std::optional<JobRecord> job;
    try {
      job = store_.courses().claim_next_job(server_id_);
    } catch (const std::exception& e) {
      if (log_) log_(std::string("grading jobs: ") + e.what());
    }
    {
      std::unique_lock lock(mutex_);
      if (stop_) return;
      if (!job) {
        wake_.wait_for(lock, std::chrono::seconds(1), [this] { return stop_ || pending_; });
        pending_ = false;
        continue;
      }
      busy_ = true;
      current_job_ = job->id;
      current_ = {};
    }
    run_job(*job);
    {
      std::lock_guard lock(mutex_);
      busy_ = false;
      current_job_ = 0;
    }
  }
}

void GradingJobs::run_job(const JobRecord& job) {
  CourseStore& courses = store_.courses();
  auto fail = [&](const std::string& why) {
    if (log_) log_("grading job " + std::to_string(job.id) + " failed: " + why);
    try {
      courses.finish_job(job.id, "failed", why, 0, 0, unix_ms());
    } catch (const std::exception& e) {
      if (log_) log_(std::string("grading jobs: ") + e.what());
    }
  };
  try {
    const auto a = courses.get_assignment(job.assignment_id);
    if (!a) return fail("the assignment was deleted");
    grading::Assignment assignment;
    try {
      assignment = grading::parse_assignment(a->spec);
    } catch (const grading::GradingError& e) {
      return fail(e.what());
    }
    std::vector<std::int64_t> ids;
    std::vector<json> inputs;
    for (const auto id : job.submission_ids) {
      auto s = courses.get_submission(id);
      if (!s) continue;
      ids.push_back(id);
      inputs.push_back(s->submission);
    }
    const auto plants = static_cast<std::int64_t>(assignment.plant_count());
    const auto planned = static_cast<std::int64_t>(inputs.size()) * plants;
    courses.start_job(job.id, planned, unix_ms());
    {
      std::lock_guard lock(mutex_);
      current_ = {0, planned};
    }
    std::size_t persisted_decile = 0;
    grading::BatchOptions options;
    options.threads = threads_;
    options.progress = [&](std::size_t done, std::size_t total) {
      // Called from the batch's worker threads, not always in the order of `done`: the job's
      // progress only goes up.
      bool persist = false;
      {
        std::lock_guard lock(mutex_);
        if (stop_) throw Abandoned{};
        if (static_cast<std::int64_t>(done) < current_.done) return;
        current_ = {static_cast<std::int64_t>(done), static_cast<std::int64_t>(total)};
        // In the store at every tenth (the end is written by finish_job).
        const std::size_t decile = total > 0 ? done * 10 / total : 10;
        if (decile > persisted_decile && done < total) {
          persisted_decile = decile;
          persist = true;
        }
      }
      if (persist) courses.update_job_progress(job.id, static_cast<std::int64_t>(done), static_cast<std::int64_t>(total));
    };
    std::vector<grading::BatchEntry> results;
    try {
      results = grading::grade_batch(assignment, inputs, options);
    } catch (const Abandoned&) {
      return;   // stays running in the store: the next start() queues it again
    }
    std::int64_t runs = 0;
    const auto graded_at = unix_ms();
    for (std::size_t i = 0; i < results.size(); ++i) {
      if (results[i].grade) {
        const grading::Grade& g = *results[i].grade;
        GradeRecord r;
        r.submission_id = ids[i];
        r.job_id = job.id;
        r.rubric_version = a->rubric_version;
        r.grade = grading::to_json(g);
        r.student_view = grading::student_view(g);
        r.points = g.points_earned;
        r.max_points = g.max_points;
        r.software_version = g.software_version;
        r.graded_at_ms = graded_at;
        courses.store_grade(r);
        runs += plants;
        if (on_graded_)
          if (const auto sub = courses.get_submission(ids[i])) on_graded_(a->id, sub->student_id);
      } else {
        courses.refuse_submission(ids[i], results[i].error);
      }
    }
    courses.finish_job(job.id, "done", "", runs, runs, unix_ms());
  } catch (const std::exception& e) {
    fail(e.what());
  }
}

}  // namespace maglev::server
