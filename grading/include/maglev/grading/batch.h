// Batch grading: many submissions × every plant of an assignment, in parallel on a small pool of
// std::threads. Each (submission, plant) run is independent and deterministic (its document and
// seed fix it), so the result does not depend on the number of threads or on scheduling.
#pragma once

#include "maglev/grading/grader.h"

#include <cstddef>
#include <functional>
#include <optional>
#include <vector>

namespace maglev::grading {

struct BatchOptions {
  unsigned threads = 0;   // 0: std::thread::hardware_concurrency() (at least 1)
  // Called after each (submission, plant) run with the runs done so far and the total
  // (accepted submissions × plants; refused submissions do not run). Calls are serialized
  // (never two at once) and `done` increases by one each call up to `total`; they come from
  // the worker threads, so keep the callback short.
  std::function<void(std::size_t done, std::size_t total)> progress;
};

struct BatchEntry {
  std::optional<Grade> grade;   // empty when the submission was refused
  json error;                   // GradingError::to_json() when refused, else null
};

// One entry per submission, in order. A refused submission is an entry with its error, never an
// exception; what the progress callback throws is rethrown after the workers stop, and
// std::system_error if a thread cannot start.
std::vector<BatchEntry> grade_batch(const Assignment& assignment, const std::vector<json>& submissions,
                                    const BatchOptions& options = {});

// The batch as JSON: [{"grade": to_json(grade)} | {"error": ...}, ...].
json to_json(const std::vector<BatchEntry>& batch);

}  // namespace maglev::grading
