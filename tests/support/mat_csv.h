// A run's CSV export (GET /api/runs/{id}/trace.csv) against its MAT file (trace.mat), read with
// libmatio: for tests/server/trace_mat_test.cpp and the mat_csv_compare tool of the browser
// tests. Header-only; the user links libmatio (PkgConfig::MATIO).
#pragma once

#include <matio.h>

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace mat_csv {

struct MatVarFree {
  void operator()(matvar_t* v) const { Mat_VarFree(v); }
};
using MatVar = std::unique_ptr<matvar_t, MatVarFree>;

struct MatClose {
  void operator()(mat_t* m) const { Mat_Close(m); }
};
using MatFile = std::unique_ptr<mat_t, MatClose>;

// The CSV: the header's column names and each column's values, parsed exactly (from_chars).
struct Csv {
  std::vector<std::string> columns;
  std::vector<std::vector<double>> values;   // values[column][row]
  std::vector<std::vector<std::string>> text;   // the cells as written (kept when keep_text)
  std::size_t rows() const { return values.empty() ? 0 : values[0].size(); }
};

inline std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (true) {
    const auto comma = line.find(',', start);
    out.push_back(line.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    if (comma == std::string::npos) return out;
    start = comma + 1;
  }
}

// Parses the CSV text; on a malformed line, returns nullopt with the reason in *error.
inline std::optional<Csv> parse_csv(const std::string& body, std::string* error, bool keep_text = false) {
  Csv csv;
  std::istringstream in(body);
  std::string line;
  if (!std::getline(in, line)) {
    *error = "the CSV is empty (no header line)";
    return std::nullopt;
  }
  csv.columns = split(line);
  csv.values.resize(csv.columns.size());
  if (keep_text) csv.text.resize(csv.columns.size());
  for (std::size_t row = 0; std::getline(in, line); ++row) {
    const auto cells = split(line);
    if (cells.size() != csv.columns.size()) {
      *error = "CSV row " + std::to_string(row) + " has " + std::to_string(cells.size()) + " cells, the header " +
               std::to_string(csv.columns.size());
      return std::nullopt;
    }
    for (std::size_t c = 0; c < cells.size(); ++c) {
      double x = 0;
      const auto& s = cells[c];
      const auto res = std::from_chars(s.data(), s.data() + s.size(), x);
      if (res.ec != std::errc() || res.ptr != s.data() + s.size()) {
        *error = "CSV row " + std::to_string(row) + ", column " + csv.columns[c] + ": '" + s + "' is not a number";
        return std::nullopt;
      }
      csv.values[c].push_back(x);
      if (keep_text) csv.text[c].push_back(s);
    }
  }
  return csv;
}

inline std::optional<std::string> read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// The text of a char array (UTF-16 or UTF-8 data as libmatio reads it; ASCII here), or nullopt.
inline std::optional<std::string> text_of(const matvar_t* v) {
  if (!v || v->class_type != MAT_C_CHAR) return std::nullopt;
  std::size_t n = 1;
  for (int k = 0; k < v->rank; ++k) n *= v->dims[k];
  std::string out;
  for (std::size_t i = 0; i < n; ++i) {
    std::uint32_t c = 0;
    if (v->data_type == MAT_T_UINT16 || v->data_type == MAT_T_UTF16) c = static_cast<const std::uint16_t*>(v->data)[i];
    else if (v->data_type == MAT_T_UINT8 || v->data_type == MAT_T_UTF8 || v->data_type == MAT_T_INT8) c = static_cast<const std::uint8_t*>(v->data)[i];
    else return std::nullopt;
    if (c < 0x80) {
      out += static_cast<char>(c);
    } else if (c < 0x800) {
      out += static_cast<char>(0xC0 | (c >> 6));
      out += static_cast<char>(0x80 | (c & 0x3F));
    } else {   // a BMP character; surrogate pairs are left as they are (not in these files' names)
      out += static_cast<char>(0xE0 | (c >> 12));
      out += static_cast<char>(0x80 | ((c >> 6) & 0x3F));
      out += static_cast<char>(0x80 | (c & 0x3F));
    }
  }
  return out;
}

// The texts of a cell array of char arrays (run.columns, run.variables), or nullopt.
inline std::optional<std::vector<std::string>> texts_of(matvar_t* v) {
  if (!v || v->class_type != MAT_C_CELL) return std::nullopt;
  std::size_t n = 1;
  for (int k = 0; k < v->rank; ++k) n *= v->dims[k];
  std::vector<std::string> out;
  for (std::size_t i = 0; i < n; ++i) {
    auto t = text_of(Mat_VarGetCell(v, static_cast<int>(i)));
    if (!t) return std::nullopt;
    out.push_back(*t);
  }
  return out;
}

inline std::string hex_bits(double x) {
  std::uint64_t b;
  std::memcpy(&b, &x, 8);
  char buf[40];
  std::snprintf(buf, sizeof buf, "0x%016llx", static_cast<unsigned long long>(b));
  return buf;
}

inline std::string number(double x) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return std::string(buf) + " (" + hex_bits(x) + ")";
}

struct Comparison {
  std::optional<std::string> difference;   // the first, when there is one
  std::size_t columns = 0, rows = 0;
  std::size_t nan_cells = 0;   // compared as NaN of the same sign: the CSV's text has no NaN payload
};

// Every CSV column in the MAT file at `path` as an N×1 double vector equal to it bit for bit.
// The variable of column k is run.variables{k} when the file has a `run` struct with `columns`
// (which must be the CSV's header) and `variables`; the column's own name otherwise.
inline Comparison compare(const std::string& path, const Csv& csv) {
  Comparison out;
  out.columns = csv.columns.size();
  out.rows = csv.rows();
  MatFile mat(Mat_Open(path.c_str(), MAT_ACC_RDONLY));
  if (!mat) {
    out.difference = path + ": libmatio cannot open it as a MAT file";
    return out;
  }
  std::vector<std::string> variables = csv.columns;
  if (MatVar run{Mat_VarRead(mat.get(), "run")}; run && run->class_type == MAT_C_STRUCT) {
    const auto cols = texts_of(Mat_VarGetStructFieldByName(run.get(), "columns", 0));
    const auto vars = texts_of(Mat_VarGetStructFieldByName(run.get(), "variables", 0));
    if (cols && *cols != csv.columns) {
      out.difference = "run.columns of the MAT file is not the CSV's header";
      return out;
    }
    if (vars && vars->size() == csv.columns.size()) variables = *vars;
  }
  for (std::size_t c = 0; c < csv.columns.size(); ++c) {
    const std::string where = "column '" + csv.columns[c] + "' (variable " + variables[c] + ")";
    MatVar v{Mat_VarRead(mat.get(), variables[c].c_str())};
    if (!v) {
      out.difference = where + ": not in the MAT file";
      return out;
    }
    if (v->class_type != MAT_C_DOUBLE || v->data_type != MAT_T_DOUBLE || v->isComplex || v->rank != 2 || v->dims[1] != 1 ||
        v->dims[0] != csv.rows()) {
      out.difference = where + ": not a " + std::to_string(csv.rows()) + "x1 real double vector in the MAT file";
      return out;
    }
    const double* m = static_cast<const double*>(v->data);
    for (std::size_t r = 0; r < csv.rows(); ++r) {
      const double x = csv.values[c][r];
      if (std::isnan(x) && std::isnan(m[r]) && std::signbit(x) == std::signbit(m[r])) {
        ++out.nan_cells;
        continue;
      }
      if (std::memcmp(&x, &m[r], 8) != 0) {
        out.difference = where + ", row " + std::to_string(r) + ": the CSV has " + number(x) + ", the MAT file " + number(m[r]);
        return out;
      }
    }
  }
  return out;
}

}  // namespace mat_csv
