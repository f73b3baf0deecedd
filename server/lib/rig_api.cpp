// The physical rigs' routes of the lab's API (docs/rig.md): listing, the queue, and the
// instructors' actions. Sessions on a rig are created by POST /api/sessions with "rig".
#include "api_util.h"

#include "maglev/server/rig_manager.h"

namespace maglev::server {

std::optional<Response> App::dispatch_rigs(Call& call) {
  const std::string pat = call.route ? call.route->pattern : "";
  if (pat.rfind("/api/rigs", 0) != 0) return std::nullopt;
  const Request& req = call.req;
  const User& u = call.need_user();
  if (pat == "/api/rigs")
    return json_response(req, http::status::ok, {{"rigs", rigs_ ? rigs_->list(u) : json::array()}});
  if (!rigs_) throw HttpError{http::status::not_found, "no physical rig " + echoed(call.params["id"]) + ": this server has none"};
  const std::string& id = call.params["id"];
  const auto m = req.method();
  if (pat == "/api/rigs/{id}") return json_response(req, http::status::ok, rigs_->describe(u, id));
  if (pat == "/api/rigs/{id}/queue") {
    if (!req.body().empty()) object_with(parse_body(req), {}, "body");
    if (m == http::verb::post) return json_response(req, http::status::ok, rigs_->join(u, id));
    return json_response(req, http::status::ok, rigs_->leave(u, id));
  }
  if (pat == "/api/rigs/{id}/end-slot") {
    call.need_role(Role::instructor);
    if (!req.body().empty()) object_with(parse_body(req), {}, "body");
    return json_response(req, http::status::ok, rigs_->end_slot(u, id));
  }
  if (pat == "/api/rigs/{id}/service") {
    call.need_role(Role::instructor);
    const json body = object_with(parse_body(req), {"in_service"}, "body");
    if (!body.contains("in_service") || !body["in_service"].is_boolean())
      throw HttpError{http::status::bad_request, "body.in_service: is required, true or false"};
    return json_response(req, http::status::ok, rigs_->set_in_service(u, id, body["in_service"].get<bool>()));
  }
  return std::nullopt;
}

}  // namespace maglev::server
