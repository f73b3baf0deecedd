// Batch grading on a small pool of std::threads. The units of work are (submission, plant)
// runs, taken in order from one atomic counter; each writes only its own slot, so the result
// is the same whatever the number of threads and however they are scheduled.
#include "maglev/grading/batch.h"

#include <algorithm>
#include <atomic>
#include <exception>
#include <mutex>
#include <thread>

namespace maglev::grading {

std::vector<BatchEntry> grade_batch(const Assignment& assignment, const std::vector<json>& submissions,
                                    const BatchOptions& options) {
  const size_t plants = assignment.plant_count();
  std::vector<BatchEntry> entries(submissions.size());
  std::vector<json> controllers(submissions.size());
  std::vector<size_t> accepted;
  for (size_t s = 0; s < submissions.size(); ++s) {
    try {
      controllers[s] = submitted_controller(assignment, submissions[s]);
      accepted.push_back(s);
    } catch (const GradingError& e) {
      entries[s].error = e.to_json();
    }
  }

  const size_t total = accepted.size() * plants;
  std::vector<std::vector<PlantGrade>> results(submissions.size(), std::vector<PlantGrade>(plants));
  std::atomic<size_t> next{0};
  std::atomic<bool> stop{false};
  std::mutex progress_mutex;
  size_t done = 0;
  std::exception_ptr failure;

  auto work = [&] {
    for (;;) {
      if (stop.load()) return;
      const size_t unit = next.fetch_add(1);
      if (unit >= total) return;
      const size_t s = accepted[unit / plants];
      const size_t p = unit % plants;
      try {
        results[s][p] = grade_plant(assignment, controllers[s], p);
        std::lock_guard<std::mutex> lock(progress_mutex);
        ++done;
        if (options.progress) options.progress(done, total);
      } catch (...) {
        std::lock_guard<std::mutex> lock(progress_mutex);
        if (!failure) failure = std::current_exception();
        stop = true;
        return;
      }
    }
  };

  unsigned threads = options.threads ? options.threads : std::max(1u, std::thread::hardware_concurrency());
  threads = static_cast<unsigned>(std::min<size_t>(threads, std::max<size_t>(total, 1)));
  if (threads <= 1) {
    work();
  } else {
    std::vector<std::thread> pool;
    pool.reserve(threads);
    try {
      for (unsigned k = 0; k < threads; ++k) pool.emplace_back(work);
    } catch (...) {   // a thread that cannot start: stop the others before reporting it
      stop = true;
      for (auto& t : pool) t.join();
      throw;
    }
    for (auto& t : pool) t.join();
  }
  if (failure) std::rethrow_exception(failure);

  for (size_t s : accepted) entries[s].grade = assemble_grade(assignment, controllers[s], std::move(results[s]));
  return entries;
}

json to_json(const std::vector<BatchEntry>& batch) {
  json a = json::array();
  for (const auto& e : batch) {
    if (e.grade) a.push_back({{"grade", to_json(*e.grade)}});
    else a.push_back({{"error", e.error}});
  }
  return a;
}

}  // namespace maglev::grading
