#include "maglev/server/wall_clock.h"

#include <chrono>

namespace maglev::server {

std::int64_t unix_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

}  // namespace maglev::server
