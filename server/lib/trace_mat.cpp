// The MAT-file export of a stored run (trace_export.h): MAT version 5, zlib-compressed, written
// by libmatio into a temporary file a group of columns at a time, then streamed from it.
#include "trace_export.h"

#include "api_util.h"

#include "maglev/control/nominal_model.h"
#include "maglev/control/version.h"

#include <matio.h>

#include <fcntl.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <set>
#include <stdexcept>

namespace maglev::server {

namespace {

constexpr std::size_t kPieceBytes = 256 * 1024;
constexpr std::size_t kGroupBytes = 16 * 1024 * 1024;   // column values held at once
constexpr std::size_t kMaxName = 63;                      // MATLAB's namelengthmax

// libmatio reports through a log function; its last message on this thread goes into our errors.
thread_local std::string matio_message;

void matio_log(int level, char* message) {
  if (level & (MATIO_LOG_LEVEL_ERROR | MATIO_LOG_LEVEL_CRITICAL | MATIO_LOG_LEVEL_WARNING))
    matio_message = message ? message : "";
}

void init_matio_log() {
  static std::once_flag once;
  std::call_once(once, [] { Mat_LogInitFunc("maglev-lab", matio_log); });
}

[[noreturn]] void matio_failed(const std::string& what) {
  std::string m = "libmatio: " + what;
  if (!matio_message.empty()) m += ": " + matio_message;
  matio_message.clear();
  throw std::runtime_error(m);
}

struct MatVarFree {
  void operator()(matvar_t* v) const { Mat_VarFree(v); }
};
using MatVar = std::unique_ptr<matvar_t, MatVarFree>;

MatVar made(matvar_t* v, const char* what) {
  if (!v) matio_failed(std::string("could not make ") + what);
  return MatVar(v);
}

// ---------------------------------------------------------------- names

bool is_keyword(std::string_view s) {
  static const std::set<std::string_view> k = {"break",    "case",     "catch",    "classdef", "continue", "else",
                                               "elseif",   "end",      "for",      "function", "global",   "if",
                                               "otherwise", "parfor",  "persistent", "return", "spmd",     "switch",
                                               "try",      "while"};
  return k.count(s) > 0;
}

bool ascii_letter(unsigned char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z'); }
bool name_char(unsigned char c) { return ascii_letter(c) || (c >= '0' && c <= '9') || c == '_'; }

bool valid_name(std::string_view s) {
  if (s.empty() || s.size() > kMaxName || !ascii_letter(static_cast<unsigned char>(s[0])) || is_keyword(s)) return false;
  for (char c : s)
    if (!name_char(static_cast<unsigned char>(c))) return false;
  return true;
}

std::string name_base(std::string_view key) {
  std::string out;
  for (char ch : key) {
    const auto c = static_cast<unsigned char>(ch);
    if (c >= 0x80) {
      if ((c & 0xC0) != 0x80) out += '_';   // one "_" per UTF-8 character, not per byte
      continue;
    }
    out += name_char(c) ? ch : '_';
  }
  if (out.empty() || !ascii_letter(static_cast<unsigned char>(out[0]))) {
    out = "x" + out;
  } else if (is_keyword(out)) {
    out[0] = static_cast<char>(out[0] - 'a' + 'A');
    out = "x" + out;
  }
  if (out.size() > kMaxName) out.resize(kMaxName);
  return out;
}

// ---------------------------------------------------------------- JSON → MATLAB values

// UTF-8 → UTF-16, MATLAB's own char encoding (a bad sequence becomes U+FFFD).
std::vector<std::uint16_t> utf16(std::string_view s) {
  std::vector<std::uint16_t> out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size();) {
    const auto c = static_cast<unsigned char>(s[i]);
    const int extra = c < 0x80 ? 0 : (c & 0xE0) == 0xC0 ? 1 : (c & 0xF0) == 0xE0 ? 2 : (c & 0xF8) == 0xF0 ? 3 : -1;
    std::uint32_t cp = extra == 0 ? c : extra == 1 ? (c & 0x1Fu) : extra == 2 ? (c & 0x0Fu) : (c & 0x07u);
    bool ok = extra >= 0 && i + static_cast<std::size_t>(extra) < s.size();
    for (int k = 1; ok && k <= extra; ++k) {
      const auto d = static_cast<unsigned char>(s[i + static_cast<std::size_t>(k)]);
      ok = (d & 0xC0) == 0x80;
      cp = (cp << 6) | (d & 0x3Fu);
    }
    if (!ok || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) {
      out.push_back(0xFFFD);
      ++i;
      continue;
    }
    i += static_cast<std::size_t>(extra) + 1;
    if (cp < 0x10000) {
      out.push_back(static_cast<std::uint16_t>(cp));
    } else {
      cp -= 0x10000;
      out.push_back(static_cast<std::uint16_t>(0xD800 + (cp >> 10)));
      out.push_back(static_cast<std::uint16_t>(0xDC00 + (cp & 0x3FF)));
    }
  }
  return out;
}

// An M×N double matrix from column-major values (copied); 0×0 for none.
MatVar mat_double(const char* name, std::size_t rows, std::size_t cols, const double* values) {
  std::size_t dims[2] = {rows, cols};
  return made(Mat_VarCreate(name, MAT_C_DOUBLE, MAT_T_DOUBLE, 2, dims, rows * cols != 0 ? const_cast<double*>(values) : nullptr, 0),
              "a double array");
}

MatVar mat_char(const char* name, std::string_view text) {
  std::vector<std::uint16_t> u = utf16(text);
  std::size_t dims[2] = {u.empty() ? 0u : 1u, u.size()};
  return made(Mat_VarCreate(name, MAT_C_CHAR, MAT_T_UINT16, 2, dims, u.empty() ? nullptr : u.data(), 0), "a char array");
}

MatVar mat_logical(const char* name, bool b) {
  std::uint8_t v = b ? 1 : 0;
  std::size_t dims[2] = {1, 1};
  return made(Mat_VarCreate(name, MAT_C_UINT8, MAT_T_UINT8, 2, dims, &v, MAT_F_LOGICAL), "a logical");
}

MatVar mat_value(const char* name, const nlohmann::json& j);

MatVar mat_struct(const char* name, const nlohmann::json& object) {
  std::vector<std::string> keys;
  for (const auto& [k, v] : object.items()) keys.push_back(k);
  const std::vector<std::string> fields = matlab_names(keys);
  std::vector<const char*> ptrs;
  for (const auto& f : fields) ptrs.push_back(f.c_str());
  std::size_t dims[2] = {1, 1};
  MatVar s = made(Mat_VarCreateStruct(name, 2, dims, ptrs.data(), static_cast<unsigned>(ptrs.size())), "a struct");
  std::size_t i = 0;
  for (const auto& [k, v] : object.items()) {
    MatVar field = mat_value(nullptr, v);
    Mat_VarSetStructFieldByName(s.get(), fields[i++].c_str(), 0, field.release());   // the struct owns it now
  }
  return s;
}

MatVar mat_cell(const char* name, const nlohmann::json& array) {
  std::size_t dims[2] = {1, array.size()};
  MatVar c = made(Mat_VarCreate(name, MAT_C_CELL, MAT_T_CELL, 2, dims, nullptr, 0), "a cell array");
  for (std::size_t i = 0; i < array.size(); ++i) Mat_VarSetCell(c.get(), static_cast<int>(i), mat_value(nullptr, array[i]).release());
  return c;
}

bool all_numbers(const nlohmann::json& array) {
  for (const auto& e : array)
    if (!e.is_number()) return false;
  return true;
}

// An array of equally long, non-empty arrays of numbers.
bool is_matrix(const nlohmann::json& array) {
  if (array.empty() || !array[0].is_array() || array[0].empty()) return false;
  for (const auto& row : array)
    if (!row.is_array() || row.size() != array[0].size() || !all_numbers(row)) return false;
  return true;
}

MatVar mat_array(const char* name, const nlohmann::json& array) {
  if (array.empty()) return mat_double(name, 0, 0, nullptr);
  if (all_numbers(array)) {
    std::vector<double> v;
    for (const auto& e : array) v.push_back(e.get<double>());
    return mat_double(name, 1, v.size(), v.data());
  }
  if (is_matrix(array)) {
    const std::size_t m = array.size(), n = array[0].size();
    std::vector<double> v(m * n);
    for (std::size_t i = 0; i < m; ++i)
      for (std::size_t k = 0; k < n; ++k) v[k * m + i] = array[i][k].get<double>();   // column-major
    return mat_double(name, m, n, v.data());
  }
  return mat_cell(name, array);
}

MatVar mat_value(const char* name, const nlohmann::json& j) {
  if (j.is_object()) return mat_struct(name, j);
  if (j.is_array()) return mat_array(name, j);
  if (j.is_string()) return mat_char(name, j.get_ref<const std::string&>());
  if (j.is_boolean()) return mat_logical(name, j.get<bool>());
  if (j.is_number()) {
    const double x = j.get<double>();
    return mat_double(name, 1, 1, &x);
  }
  return mat_double(name, 0, 0, nullptr);   // null
}

// ---------------------------------------------------------------- the file

class MatSource final : public BodySource {
 public:
  MatSource(Store& store, MatTrace what) : store_(store), t_(std::move(what)) {
    init_matio_log();
    variables_ = matlab_names(t_.columns, {"units", "document", "metrics", "run"});
    rows_ = static_cast<std::size_t>(t_.extent.rows);
    group_ = std::max<std::size_t>(1, kGroupBytes / std::max<std::size_t>(rows_ * 8, 1));
    try {
      open_file();
      write_small_variables();
    } catch (...) {
      release();   // no destructor runs for an object not made: its file goes here
      throw;
    }
  }
  ~MatSource() override { release(); }
  MatSource(const MatSource&) = delete;
  MatSource& operator=(const MatSource&) = delete;

  bool next(std::string& out) override {
    if (mat_) {
      if (next_column_ < t_.columns.size()) write_column_group();
      else finish_file();
      return true;   // nothing sent yet: the next call goes on
    }
    if (fd_ < 0) return false;
    const std::size_t start = out.size();
    out.resize(start + kPieceBytes);
    ssize_t n;
    do {
      n = ::read(fd_, out.data() + start, kPieceBytes);
    } while (n < 0 && errno == EINTR);
    if (n < 0) throw std::runtime_error(std::string("reading the MAT file back: ") + std::strerror(errno));
    out.resize(start + static_cast<std::size_t>(n));
    if (n == 0) {
      ::close(fd_);
      fd_ = -1;
      return false;
    }
    return true;
  }

 private:
  void open_file() {
    std::string name;
    try {
      name = (std::filesystem::temp_directory_path() / ("maglev-run-" + std::to_string(t_.run_id) + "-XXXXXX.mat")).string();
    } catch (const std::filesystem::filesystem_error& e) {
      refuse(e.what());
    }
    const int fd = ::mkstemps(name.data(), 4);
    if (fd < 0) refuse(name + ": " + std::strerror(errno));
    ::close(fd);
    path_ = name;
    // The header's text: without a date (libmatio's default has one), so that a run's file is
    // the same every time; at most 116 characters.
    const std::string header = std::string("MATLAB 5.0 MAT-file, Created by: maglev-lab ") + software_version() + " (libmatio " +
                               MATIO_VERSION_STR + "), run " + std::to_string(t_.run_id);
    mat_ = Mat_CreateVer(path_.c_str(), header.c_str(), MAT_FT_MAT5);
    if (!mat_) refuse(path_ + ": libmatio cannot create it" + (matio_message.empty() ? "" : ": " + matio_message));
  }

  // Whatever is left of the file: closed and unlinked.
  void release() noexcept {
    if (mat_) Mat_Close(mat_);
    mat_ = nullptr;
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
    if (!path_.empty()) ::unlink(path_.c_str());
    path_.clear();
  }

  [[noreturn]] static void refuse(const std::string& why) {
    std::fprintf(stderr, "maglev-lab: cannot write a MAT file: %s\n", config::excerpt(why, 300).c_str());
    throw HttpError{http::status::service_unavailable,
                    "the server cannot write the MAT file now (its temporary directory); the CSV export works without one", nullptr, 5};
  }

  void write(matvar_t* v) {
    if (Mat_VarWrite(mat_, v, MAT_COMPRESSION_ZLIB) != 0) matio_failed(std::string("writing ") + (v->name ? v->name : "a variable"));
  }

  void write_small_variables() {
    nlohmann::json run = t_.run;
    run["columns"] = t_.columns;
    run["variables"] = variables_;
    run["rows"] = t_.extent.rows;
    write(mat_value("run", run).get());
    std::string input_unit;
    try {
      input_unit = control::make_nominal_model(t_.preset)->input_unit();
    } catch (const std::exception&) {
      // a preset this server does not know: `command` without its unit
    }
    // The fields are the variables' names, in the columns' order (valid names already).
    std::vector<const char*> fields;
    for (const auto& v : variables_) fields.push_back(v.c_str());
    std::size_t dims[2] = {1, 1};
    MatVar u = made(Mat_VarCreateStruct("units", 2, dims, fields.data(), static_cast<unsigned>(fields.size())), "units");
    for (std::size_t c = 0; c < t_.columns.size(); ++c)
      Mat_VarSetStructFieldByName(u.get(), fields[c], 0, mat_char(nullptr, trace_column_unit(t_.columns[c], input_unit)).release());
    write(u.get());
    write(mat_value("document", t_.document).get());
    write(mat_value("metrics", t_.metrics).get());
  }

  // The next columns that fit in kGroupBytes (at least one), from one pass over the chunks.
  void write_column_group() {
    const std::size_t ncols = t_.columns.size();
    const std::size_t group = std::min(ncols - next_column_, group_);
    // One block for every group, made once (on whichever handler thread comes first).
    values_.resize(std::min(ncols, group_) * rows_);
    std::size_t row = 0;
    for (std::int64_t i = 0; i < t_.extent.chunks; ++i) {
      const auto chunk = store_.trace_chunk(t_.run_id, i);
      if (!chunk || chunk->data.size() != static_cast<std::size_t>(chunk->sample_count) * ncols * 8 ||
          row + static_cast<std::size_t>(chunk->sample_count) > rows_)
        throw StoreError("trace chunk " + std::to_string(i) + " of run " + std::to_string(t_.run_id) +
                         (chunk ? " does not fit the trace" : " is gone (the run was deleted?)"));
      for (std::int64_t r = 0; r < chunk->sample_count; ++r, ++row)
        for (std::size_t g = 0; g < group; ++g)
          std::memcpy(&values_[g * rows_ + row], chunk->data.data() + (static_cast<std::size_t>(r) * ncols + next_column_ + g) * 8, 8);
    }
    if (row != rows_) throw StoreError("run " + std::to_string(t_.run_id) + ": the trace chunks hold " + std::to_string(row) +
                                       " samples, not " + std::to_string(rows_));
    for (std::size_t g = 0; g < group; ++g) {
      std::size_t dims[2] = {rows_, 1};
      MatVar v = made(Mat_VarCreate(variables_[next_column_ + g].c_str(), MAT_C_DOUBLE, MAT_T_DOUBLE, 2, dims,
                                    rows_ ? values_.data() + g * rows_ : nullptr, MAT_F_DONT_COPY_DATA),
                      "a column");
      write(v.get());
    }
    next_column_ += group;
  }

  // Closes the file, opens it for reading and unlinks it: nothing is left behind whatever follows.
  void finish_file() {
    const int err = Mat_Close(mat_);
    mat_ = nullptr;
    if (err != 0) matio_failed("closing the file");
    fd_ = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd_ < 0) throw std::runtime_error("opening the MAT file written: " + std::string(std::strerror(errno)));
    ::unlink(path_.c_str());
    path_.clear();
  }

  Store& store_;
  MatTrace t_;
  std::vector<std::string> variables_;
  std::size_t rows_ = 0;
  std::size_t group_ = 1;          // columns per pass over the chunks
  std::vector<double> values_;     // their values: group_ × rows_
  std::string path_;
  mat_t* mat_ = nullptr;
  int fd_ = -1;
  std::size_t next_column_ = 0;
};

}  // namespace

std::vector<std::string> matlab_names(const std::vector<std::string>& keys, const std::vector<std::string>& reserved) {
  std::set<std::string> used(reserved.begin(), reserved.end());
  std::vector<std::string> out(keys.size());
  for (std::size_t i = 0; i < keys.size(); ++i)
    if (valid_name(keys[i]) && used.insert(keys[i]).second) out[i] = keys[i];
  for (std::size_t i = 0; i < keys.size(); ++i) {
    if (!out[i].empty()) continue;
    const std::string base = name_base(keys[i]);
    std::string name = base;
    for (int n = 2; used.count(name); ++n) {
      const std::string suffix = "_" + std::to_string(n);
      name = base.substr(0, kMaxName - suffix.size()) + suffix;
    }
    used.insert(name);
    out[i] = name;
  }
  return out;
}

std::string trace_column_unit(const std::string& column, const std::string& input_unit) {
  const auto ends = [&](std::string_view suffix) {
    return column.size() > suffix.size() && column.compare(column.size() - suffix.size(), suffix.size(), suffix) == 0;
  };
  if (column == "command") return input_unit;
  if (column == "saturated") return "1";
  if (ends("_m_per_s")) return "m/s";
  if (ends("_m_s")) return "m*s";
  if (ends("_m")) return "m";
  if (ends("_A")) return "A";
  if (ends("_V")) return "V";
  if (ends("_s")) return "s";
  return "";
}

std::unique_ptr<BodySource> mat_trace_source(Store& store, MatTrace what) {
  return std::make_unique<MatSource>(store, std::move(what));
}

}  // namespace maglev::server
