// Routes for operators and clients: liveness, Prometheus metrics, the OpenAPI document, the
// software version (docs/server.md).
#include "lab.h"
#include "maglev/control/version.h"

namespace maglev::server {
namespace {

Answer health(Lab& lab, Call& call) {
  const int version = lab.store.schema_version();
  return reply(call, {{"status", "ok"}, {"version", software_version()}, {"schema_version", version}});
}

Answer metrics(Lab& lab, Call& call) {
  return make_response(call.req, http::status::ok, lab.metrics.prometheus_text(), "text/plain; version=0.0.4");
}

Answer openapi(Lab&, Call& call) { return reply(call, openapi_document()); }

Answer version(Lab&, Call& call) { return reply(call, {{"version", software_version()}}); }

}  // namespace

std::vector<Route> ops_routes() {
  using v = http::verb;
  return {
      {v::get, "/healthz", "liveness and database check", health},
      {v::get, "/metrics", "Prometheus metrics", metrics},
      {v::get, "/api/openapi.json", "this API's OpenAPI 3 document", openapi},
      {v::get, "/api/version", "software version", version},
  };
}

}  // namespace maglev::server
