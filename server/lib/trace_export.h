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

}  // namespace maglev::server
