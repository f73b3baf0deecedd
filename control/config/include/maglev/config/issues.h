// Refusals of the lab's documents, and the strict JSON reader every parser uses.
//
// Every document the lab reads (an experiment, a design, an assignment spec, a rig file, an
// identification experiment) is refused the same way: with every problem found, each an issue
// naming its JSON path ("controller.parameters.Q[2]"), the offending value and what is accepted,
// thrown as one IssueError (ConfigError for experiments and designs; the rig file's and the
// grader's errors derive from it too). The reader marks the keys it reads, so that an unknown
// field is an issue too, and checks numbers against a Range.
//
//   Issues issues;
//   ObjectReader r(doc, "plant", issues);
//   const double m = r.number("mass_kg", std::nullopt, positive());
//   r.finish();                 // unknown fields of doc
//   issues.throw_if_any();      // ConfigError listing everything found
#pragma once

#include "maglev/config/json_text.h"
#include "maglev/control/types.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace maglev::config {

using json = nlohmann::json;

struct ConfigIssue {
  std::string path;      // e.g. "controller.parameters.Q[2]"; "" for the whole document
  std::string value;     // the offending value as JSON text ("" when the field is missing)
  std::string message;   // what is accepted
};

// A refusal: what was refused ("experiment document refused") and every issue, bounded for an
// answer (bounded_issues: at most 50, each short) before anything is made of them. what() is
// "<refused> (N problems): path = value: message; ...".
class IssueError : public std::runtime_error {
 public:
  IssueError(const std::string& refused, std::vector<ConfigIssue> issues);
  const std::vector<ConfigIssue>& issues() const { return issues_; }
  // {"error": what(), "issues": [{"path", "value", "message"}, ...]}
  json to_json() const;

 private:
  std::vector<ConfigIssue> issues_;
};

// An experiment document (or a design document) refused.
class ConfigError : public IssueError {
 public:
  explicit ConfigError(std::vector<ConfigIssue> issues) : IssueError("experiment document refused", std::move(issues)) {}
};

// The issues found so far.
class Issues {
 public:
  // `value` is dumped short (short_dump): an issue echoes only a prefix of a long value.
  void add(std::string path, const json* value, std::string message) {
    list_.push_back({std::move(path), value ? short_dump(*value) : std::string(), std::move(message)});
  }
  bool empty() const { return list_.empty(); }
  size_t size() const { return list_.size(); }
  void throw_if_any() const {
    if (!list_.empty()) throw ConfigError(list_);
  }
  std::vector<ConfigIssue>& list() { return list_; }

 private:
  std::vector<ConfigIssue> list_;
};

std::string join(const std::vector<std::string>& v);   // "a, b, c"
std::string index_path(const std::string& path, size_t i);   // "path[i]"
std::string num_text(double v);                        // 12 significant digits

// A number range for validation messages.
struct Range {
  double min = -INFINITY, max = INFINITY;
  bool min_open = false, max_open = false;
  bool contains(double v) const {
    if (min_open ? !(v > min) : !(v >= min)) return false;
    if (max_open ? !(v < max) : !(v <= max)) return false;
    return true;
  }
  std::string text() const;   // "a finite number in [0, 1)"
};
inline Range any() { return {}; }
inline Range positive() { return {0.0, INFINITY, true, false}; }
inline Range non_negative() { return {0.0, INFINITY, false, false}; }
inline Range between(double a, double b) { return {a, b, false, false}; }

// Reads one JSON object: every key read is marked known; finish() reports the others.
class ObjectReader {
 public:
  ObjectReader(const json& j, std::string path, Issues& issues);
  bool ok() const { return ok_; }
  const std::string& path() const { return path_; }
  std::string child(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

  const json* get(const std::string& key);
  bool has(const std::string& key) const { return ok_ && j_.contains(key); }

  // A required or defaulted number. Returns NaN after reporting a problem.
  double number(const std::string& key, std::optional<double> fallback, Range range = any());
  // An integer in [min, max].
  std::optional<long long> integer(const std::string& key, std::optional<long long> fallback, long long min,
                                   long long max);
  // One of the accepted strings.
  std::string choice(const std::string& key, const std::vector<std::string>& accepted,
                     std::optional<std::string> fallback);
  // Reports every key that was never read.
  void finish();

  static double check_number(const json& v, const std::string& path, Range range, Issues& issues);

 private:
  const json& j_;
  std::string path_;
  Issues& issues_;
  bool ok_;
  std::set<std::string> known_;
};

// A vector of finite numbers (a JSON array), optionally of a fixed length.
std::optional<control::Vector> read_vector(const json& v, const std::string& path, Issues& issues,
                                           std::optional<size_t> length = std::nullopt, Range range = any());
// A matrix as an array of rows of equal length.
std::optional<control::Matrix> read_matrix(const json& v, const std::string& path, Issues& issues);
// Poles as [re, im] pairs or plain real numbers.
std::optional<control::ComplexVector> read_poles(const json& v, const std::string& path, Issues& issues);

json to_json(const control::Vector& v);
json to_json(const control::Matrix& m);
json to_json(const control::ComplexVector& v);   // [[re, im], ...]

}  // namespace maglev::config
