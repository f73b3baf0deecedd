// The wall clock as the store keeps it: milliseconds since the Unix epoch (created_at_ms,
// started_at_ms, expires_at_ms ...). Durations and pacing use steady_clock instead.
#pragma once

#include <cstdint>

namespace maglev::server {

std::int64_t unix_ms();

}  // namespace maglev::server
