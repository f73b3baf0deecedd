// The rig routes of the lab's API (see App::routes() in api.cpp for the list).
#include "api_util.h"

namespace maglev::server {

std::optional<Response> App::dispatch_rigs(Call& call) {
  (void)call;
  return std::nullopt;
}

}  // namespace maglev::server
