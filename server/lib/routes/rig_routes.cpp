// The physical rigs' routes (docs/rig.md): listing, the queue, and the instructors' actions.
// Sessions on a rig are created by POST /api/sessions with "rig" (session_routes.cpp).
#include "lab.h"

#include "maglev/server/rig_manager.h"

namespace maglev::server {
namespace {

// The rigs, or 404 on a server without any.
RigManager& rigs_of(Lab& lab, const Call& call) {
  if (!lab.rigs)
    throw HttpError{http::status::not_found, "no physical rig " + echoed(call.params.at("id")) + ": this server has none"};
  return *lab.rigs;
}

Answer list_rigs(Lab& lab, Call& call) {
  const User& u = call.need_user();
  return reply(call, {{"rigs", lab.rigs ? lab.rigs->list(u) : json::array()}});
}

Answer get_rig(Lab& lab, Call& call) {
  const User& u = call.need_user();
  return reply(call, rigs_of(lab, call).describe(u, call.params["id"]));
}

Answer join_queue(Lab& lab, Call& call) {
  const User& u = call.need_user();
  RigManager& rigs = rigs_of(lab, call);
  no_body(call);
  return reply(call, rigs.join(u, call.params["id"]));
}

Answer leave_queue(Lab& lab, Call& call) {
  const User& u = call.need_user();
  RigManager& rigs = rigs_of(lab, call);
  no_body(call);
  return reply(call, rigs.leave(u, call.params["id"]));
}

Answer end_slot(Lab& lab, Call& call) {
  const User& u = call.need_user();
  RigManager& rigs = rigs_of(lab, call);
  call.need_role(Role::instructor);
  no_body(call);
  return reply(call, rigs.end_slot(u, call.params["id"]));
}

Answer set_service(Lab& lab, Call& call) {
  const User& u = call.need_user();
  RigManager& rigs = rigs_of(lab, call);
  call.need_role(Role::instructor);
  const json body = object_with(parse_body(call.req), {"in_service"}, "body");
  if (!body.contains("in_service") || !body["in_service"].is_boolean())
    throw HttpError{http::status::bad_request, "body.in_service: is required, true or false"};
  return reply(call, rigs.set_in_service(u, call.params["id"], body["in_service"].get<bool>()));
}

}  // namespace

std::vector<Route> rig_routes() {
  using v = http::verb;
  return {
      {v::get, "/api/rigs", "the physical rigs: state, queue, your position and wait", list_rigs},
      {v::get, "/api/rigs/{id}", "one physical rig", get_rig},
      {v::post, "/api/rigs/{id}/queue", "join the rig's queue (granted at once when it is free)", join_queue},
      {v::delete_, "/api/rigs/{id}/queue", "leave the rig's queue, or give up its slot", leave_queue},
      {v::post, "/api/rigs/{id}/end-slot", "end the holder's slot (instructor)", end_slot},
      {v::post, "/api/rigs/{id}/service", "take the rig out of service or back into it (instructor)", set_service},
  };
}

}  // namespace maglev::server
