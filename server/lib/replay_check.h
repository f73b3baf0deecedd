// POST /api/runs/{id}/replay's comparison: the stored document re-run in batch with its recorded
// changes, compared with the stored trace bit for bit, one stored chunk in memory at a time.
// Internal to the server library (routes/run_routes.cpp).
#pragma once

#include "maglev/server/store.h"

#include <nlohmann/json.hpp>

namespace maglev::server {

// {"run_id", "samples_stored", "samples_replayed", "matches"} and, when it does not match,
// "reason" (another length or other columns) or "first_difference" {"sample", "column"}.
// Throws config::ConfigError for a document the current code refuses.
nlohmann::json compare_replay(Store& store, std::int64_t run_id, const RunDetail& run);

}  // namespace maglev::server
