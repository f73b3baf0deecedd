#include "replay_check.h"

#include "maglev/server/live_run.h"

#include <cstring>

namespace maglev::server {

nlohmann::json compare_replay(Store& store, std::int64_t id, const RunDetail& run) {
  const size_t cols = run.columns.size();
  const TraceExtent extent = store.trace_extent(id);
  const std::int64_t rows = extent.rows;
  auto replayed = replay_run(run.document, run.changes, static_cast<long>(rows));
  const auto& tr = replayed->loop().trace();
  nlohmann::json result = {{"run_id", id}, {"samples_stored", rows}, {"samples_replayed", tr.rows()}};
  bool same_columns = tr.columns() == cols;
  for (size_t c = 0; same_columns && c < cols; ++c) same_columns = tr.column_names()[c] == run.columns[c];
  if (!same_columns || static_cast<std::int64_t>(tr.rows()) != rows) {
    result["matches"] = false;
    result["reason"] = same_columns ? "the replay has another number of samples" : "the replay records other columns";
    return result;
  }
  bool matches = true;
  for (std::int64_t k = 0; k < extent.chunks && matches; ++k) {
    auto chunk = store.trace_chunk(id, k);
    if (!chunk) break;
    const auto replayed_rows = trace_chunk(tr, static_cast<long>(chunk->first_sample), static_cast<long>(chunk->sample_count));
    if (replayed_rows.data == chunk->data) continue;
    matches = false;
    for (size_t i = 0; i + 8 <= chunk->data.size() && i + 8 <= replayed_rows.data.size(); i += 8)
      if (std::memcmp(&chunk->data[i], &replayed_rows.data[i], 8) != 0) {
        const size_t cell = i / 8;
        result["first_difference"] = {{"sample", static_cast<std::size_t>(chunk->first_sample) + cell / cols},
                                      {"column", run.columns[cell % cols]}};
        break;
      }
  }
  result["matches"] = matches;
  return result;
}

}  // namespace maglev::server
