// A stored run's trace as CSV or JSON, read from the store one chunk at a time and written in
// pieces of about 256 KiB (App's BodySource), so that an export of any length takes the memory
// of one chunk and one piece, and a handler thread only for a piece at a time. Internal to the
// server library (api.cpp).
#pragma once

#include "maglev/server/api.h"
#include "maglev/server/store.h"

#include <memory>
#include <string>
#include <vector>

namespace maglev::server {

// The CSV of GET /api/runs/{id}/trace.csv: a header line of the column names, then one line per
// sample, every value with 17 significant digits (%.17g).
std::unique_ptr<BodySource> csv_trace_source(Store& store, std::int64_t run_id, std::vector<std::string> columns);

// The JSON of GET /api/runs/{id}/trace.json: {"run_id", "sample_time_s", "rows", "columns",
// "data": {column: [values]}}, numbers in their shortest round-trip form, NaN and infinities as
// null.
std::unique_ptr<BodySource> json_trace_source(Store& store, std::int64_t run_id, std::vector<std::string> columns,
                                              double sample_time_s);

// What GET /api/runs/{id}/trace.mat writes (trace_mat.cpp, docs/server.md "The MAT file").
struct MatTrace {
  std::int64_t run_id = 0;
  std::vector<std::string> columns;   // the run's columns, the CSV's header
  std::string preset;                 // the unit of `command` is its input's
  nlohmann::json run;                 // the run's summary (run_summary_json) without its metrics
  nlohmann::json document;
  nlohmann::json metrics;
  TraceExtent extent;                 // the chunks exported: those stored when the request came
};

// The largest column a MAT version 5 file holds (its element sizes are 32-bit): a run with more
// samples is refused (413) before anything is written.
constexpr std::int64_t kMatMaxRows = (std::int64_t{1} << 31) / 8 - 1;

// The MAT file (version 5, zlib-compressed) of GET /api/runs/{id}/trace.mat: every column as a
// double column vector, `units`, `document`, `metrics` and `run` as structs. libmatio writes it
// into a temporary file of the system's temporary directory (TMPDIR, else /tmp) — the small
// variables at once (throws an HttpError 503 when the file cannot be made), then a group of
// columns of at most 16 MiB per call of next(), reading the chunks once per group — and the
// file is then sent in pieces. It is unlinked as soon as it is written, and when the source is
// destroyed (an error, a client gone) whatever is left of it goes with it.
std::unique_ptr<BodySource> mat_trace_source(Store& store, MatTrace what);

// A trace column's unit, from the suffix its name carries (docs/experiment.md): m, m/s, m*s, A,
// V, s; `command` the preset's input unit ("1": dimensionless), `saturated` "1"; "" when the
// name does not say (a transfer function's states, controller_state_k).
std::string trace_column_unit(const std::string& column, const std::string& input_unit);

// MATLAB names for `keys` (struct fields, variables), in order: a valid name that is not in
// `reserved` stays as it is; any other character than a letter, digit or underscore becomes
// "_" (one per UTF-8 character), a name that does not start with a letter or is a MATLAB
// keyword gets an "x" in front (a keyword also capitalized: end → xEnd), names are cut to 63
// characters, and a name already taken gets "_2", "_3", … The valid names are claimed first, so
// that they never move.
std::vector<std::string> matlab_names(const std::vector<std::string>& keys, const std::vector<std::string>& reserved = {});

}  // namespace maglev::server
