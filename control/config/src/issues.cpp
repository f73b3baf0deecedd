// Refusals and the strict JSON reader (issues.h).
#include "maglev/config/issues.h"

#include <sstream>

namespace maglev::config {

namespace {

std::string summary(const std::string& refused, const std::vector<ConfigIssue>& issues) {
  std::string s = refused + " (" + std::to_string(issues.size()) + (issues.size() == 1 ? " problem): " : " problems): ");
  for (size_t k = 0; k < issues.size(); ++k) {
    const auto& i = issues[k];
    s += (k ? "; " : "") + (i.path.empty() ? std::string("(document)") : i.path) +
         (i.value.empty() ? "" : " = " + i.value) + ": " + i.message;
  }
  return excerpt(s, 8000);
}

}  // namespace

// The issues are bounded (count and lengths) before anything is made of them: a refusal never
// echoes more than a short prefix of what it refused.
IssueError::IssueError(const std::string& refused, std::vector<ConfigIssue> issues)
    : std::runtime_error(""), issues_(bounded_issues(std::move(issues))) {
  static_cast<std::runtime_error&>(*this) = std::runtime_error(summary(refused, issues_));
}

json IssueError::to_json() const { return {{"error", what()}, {"issues", issues_json(issues_)}}; }

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s;
}

std::string index_path(const std::string& path, size_t i) { return path + "[" + std::to_string(i) + "]"; }

std::string num_text(double v) {
  std::ostringstream os;
  os.precision(12);
  os << v;
  return os.str();
}

std::string Range::text() const {
  if (std::isinf(min) && std::isinf(max)) return "a finite number";
  if (std::isinf(max)) return std::string("a finite number ") + (min_open ? "> " : ">= ") + num_text(min);
  if (std::isinf(min)) return std::string("a finite number ") + (max_open ? "< " : "<= ") + num_text(max);
  return std::string("a finite number in ") + (min_open ? "(" : "[") + num_text(min) + ", " + num_text(max) +
         (max_open ? ")" : "]");
}

ObjectReader::ObjectReader(const json& j, std::string path, Issues& issues)
    : j_(j), path_(std::move(path)), issues_(issues) {
  ok_ = j.is_object();
  if (!ok_) issues_.add(path_.empty() ? "(document)" : path_, &j, "must be a JSON object");
}

const json* ObjectReader::get(const std::string& key) {
  known_.insert(key);
  if (!ok_) return nullptr;
  auto it = j_.find(key);
  return it == j_.end() ? nullptr : &*it;
}

double ObjectReader::number(const std::string& key, std::optional<double> fallback, Range range) {
  const json* v = get(key);
  if (!v) {
    if (fallback) return *fallback;
    if (ok_) issues_.add(child(key), nullptr, "is required: " + range.text());
    return NAN;
  }
  return check_number(*v, child(key), range, issues_);
}

std::optional<long long> ObjectReader::integer(const std::string& key, std::optional<long long> fallback, long long min,
                                               long long max) {
  const json* v = get(key);
  if (!v) {
    if (!fallback && ok_)
      issues_.add(child(key), nullptr, "is required: an integer in [" + std::to_string(min) + ", " + std::to_string(max) + "]");
    return fallback;
  }
  if (!v->is_number_integer() || (v->is_number_unsigned() && v->get<unsigned long long>() > static_cast<unsigned long long>(max)) ||
      v->get<long long>() < min || v->get<long long>() > max) {
    issues_.add(child(key), v, "must be an integer in [" + std::to_string(min) + ", " + std::to_string(max) + "]");
    return std::nullopt;
  }
  return v->get<long long>();
}

std::string ObjectReader::choice(const std::string& key, const std::vector<std::string>& accepted,
                                 std::optional<std::string> fallback) {
  const json* v = get(key);
  if (!v) {
    if (fallback) return *fallback;
    if (ok_) issues_.add(child(key), nullptr, "is required: one of " + join(accepted));
    return {};
  }
  if (v->is_string()) {
    const auto s = v->get<std::string>();
    for (const auto& a : accepted)
      if (a == s) return s;
  }
  issues_.add(child(key), v, "must be one of " + join(accepted));
  return {};
}

void ObjectReader::finish() {
  if (!ok_) return;
  for (auto it = j_.begin(); it != j_.end(); ++it) {
    if (known_.count(it.key())) continue;
    std::vector<std::string> k(known_.begin(), known_.end());
    issues_.add(child(it.key()), &it.value(), "unknown field (accepted here: " + join(k) + ")");
  }
}

double ObjectReader::check_number(const json& v, const std::string& path, Range range, Issues& issues) {
  if (!v.is_number()) {
    issues.add(path, &v, "must be " + range.text());
    return NAN;
  }
  const double d = v.get<double>();
  if (!std::isfinite(d) || !range.contains(d)) {
    issues.add(path, &v, "must be " + range.text());
    return NAN;
  }
  return d;
}

std::optional<control::Vector> read_vector(const json& v, const std::string& path, Issues& issues,
                                           std::optional<size_t> length, Range range) {
  if (!v.is_array()) {
    issues.add(path, &v, "must be an array of numbers");
    return std::nullopt;
  }
  if (length && v.size() != *length) {
    issues.add(path, &v, "must have " + std::to_string(*length) + " entries, has " + std::to_string(v.size()));
    return std::nullopt;
  }
  control::Vector out(static_cast<Eigen::Index>(v.size()));
  bool good = true;
  for (size_t i = 0; i < v.size(); ++i) {
    const double d = ObjectReader::check_number(v[i], index_path(path, i), range, issues);
    if (std::isnan(d)) good = false;
    out(static_cast<Eigen::Index>(i)) = d;
  }
  return good ? std::optional<control::Vector>(out) : std::nullopt;
}

std::optional<control::Matrix> read_matrix(const json& v, const std::string& path, Issues& issues) {
  if (!v.is_array()) {
    issues.add(path, &v, "must be a matrix: an array of rows, each an array of numbers");
    return std::nullopt;
  }
  if (v.empty()) return control::Matrix(0, 0);
  size_t cols = 0;
  bool good = true;
  for (size_t r = 0; r < v.size(); ++r) {
    if (!v[r].is_array()) {
      issues.add(index_path(path, r), &v[r], "must be a row: an array of numbers");
      return std::nullopt;
    }
    if (r == 0) cols = v[r].size();
    else if (v[r].size() != cols) {
      issues.add(index_path(path, r), &v[r],
                 "has " + std::to_string(v[r].size()) + " entries; every row must have " + std::to_string(cols));
      good = false;
    }
  }
  if (!good) return std::nullopt;
  control::Matrix out(static_cast<Eigen::Index>(v.size()), static_cast<Eigen::Index>(cols));
  for (size_t r = 0; r < v.size(); ++r)
    for (size_t c = 0; c < cols; ++c) {
      const double d = ObjectReader::check_number(v[r][c], index_path(index_path(path, r), c), any(), issues);
      if (std::isnan(d)) good = false;
      out(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) = d;
    }
  return good ? std::optional<control::Matrix>(out) : std::nullopt;
}

std::optional<control::ComplexVector> read_poles(const json& v, const std::string& path, Issues& issues) {
  if (!v.is_array() || v.empty()) {
    issues.add(path, &v, "must be a non-empty array of poles, each a number or a [re, im] pair");
    return std::nullopt;
  }
  control::ComplexVector out(static_cast<Eigen::Index>(v.size()));
  bool good = true;
  for (size_t i = 0; i < v.size(); ++i) {
    const auto p = index_path(path, i);
    if (v[i].is_number()) {
      const double re = ObjectReader::check_number(v[i], p, any(), issues);
      good = good && !std::isnan(re);
      out(static_cast<Eigen::Index>(i)) = {re, 0.0};
    } else if (v[i].is_array() && v[i].size() == 2) {
      const double re = ObjectReader::check_number(v[i][0], p + "[0]", any(), issues);
      const double im = ObjectReader::check_number(v[i][1], p + "[1]", any(), issues);
      good = good && !std::isnan(re) && !std::isnan(im);
      out(static_cast<Eigen::Index>(i)) = {re, im};
    } else {
      issues.add(p, &v[i], "must be a number or a [re, im] pair");
      good = false;
    }
  }
  return good ? std::optional<control::ComplexVector>(out) : std::nullopt;
}

json to_json(const control::Vector& v) {
  json a = json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v(i));
  return a;
}

json to_json(const control::Matrix& m) {
  json a = json::array();
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    json row = json::array();
    for (Eigen::Index c = 0; c < m.cols(); ++c) row.push_back(m(r, c));
    a.push_back(row);
  }
  return a;
}

json to_json(const control::ComplexVector& v) {
  json a = json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(json::array({v(i).real(), v(i).imag()}));
  return a;
}

}  // namespace maglev::config
