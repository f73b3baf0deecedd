// The physical rigs' routes (docs/rig.md): listing, the queue, and the instructors' actions.
// Sessions on a rig are created by POST /api/sessions with "rig" (session_routes.cpp).
#include "lab.h"

#include "maglev/server/rig_manager.h"
#include "maglev/server/cluster.h"
#include "maglev/server/cluster_store.h"
#include "maglev/server/wall_clock.h"
#include "../session_proxy.h"

#include <cstdio>
#include <future>
#include <map>

namespace maglev::server {
namespace {

// The rigs, or 404 on a server without any.
RigManager& rigs_of(Lab& lab, const Call& call) {
  if (!lab.rigs)
    throw HttpError{http::status::not_found, "no physical rig " + echoed(call.params.at("id")) + ": this server has none"};
  return *lab.rigs;
}

// In a cluster, the rigs the other servers serve (their own rigs, the stations whose links they
// hold) as they describe them, asked with the caller's credentials: a rig listed here offline
// (its station's link is elsewhere) is replaced by its holder's entry. A server that does not
// answer in time leaves its rigs as this one lists them (offline, saying where the link is not).
void gather_rigs(Lab& lab, const Call& call, json& rigs) {
  std::vector<ServerRecord> others;
  try {
    others = lab.store.cluster().servers_with_rigs(lab.cluster->id(), unix_ms());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "maglev-lab: GET /api/rigs lists this server's rigs only: %s\n", config::excerpt(e.what(), 300).c_str());
    return;
  }
  std::map<std::string, std::size_t> index;
  for (std::size_t i = 0; i < rigs.size(); ++i) index[rigs[i].value("id", "")] = i;
  // All asked at once, each for at most 2 s (proxy_request's timeout, plus its second of
  // slack): a frozen server whose lease still runs holds this handler thread 3 s, however many
  // servers there are. At most 32 servers are asked.
  if (others.size() > 32) others.resize(32);
  std::vector<std::future<Response>> answers;
  for (const auto& server : others) {
    const auto to = parse_internal_url(server.internal_url);
    answers.push_back(std::async(std::launch::async, [&call, to] {
      if (!to) return Response(http::status::bad_gateway, 11);
      try {
        return proxy_request(call.req, *to, call.ctx.peer, std::chrono::seconds(2));
      } catch (const std::exception&) {
        return Response(http::status::bad_gateway, 11);
      }
    }));
  }
  for (std::size_t k = 0; k < others.size(); ++k) {
    const auto& server = others[k];
    const Response answer = answers[k].get();
    json theirs;
    try {
      if (answer.result() == http::status::ok) theirs = json::parse(answer.body()).at("rigs");
    } catch (const std::exception&) {
      theirs = nullptr;
    }
    if (!theirs.is_array()) {
      std::fprintf(stderr, "maglev-lab: GET /api/rigs: server %s did not list its rigs (HTTP %d: %s)\n", server.id.c_str(),
                   static_cast<int>(answer.result_int()), config::excerpt(answer.body(), 200).c_str());
      continue;
    }
    for (auto& rig : theirs) {
      if (!rig.is_object() || !rig.contains("id") || !rig["id"].is_string()) continue;
      const std::string id = rig["id"];
      auto it = index.find(id);
      if (it == index.end()) {
        index[id] = rigs.size();
        rigs.push_back(std::move(rig));
      } else if (rigs[it->second].value("state", "") == "offline" && rig.value("state", "") != "offline") {
        rigs[it->second] = std::move(rig);
      }
    }
  }
}

Answer list_rigs(Lab& lab, Call& call) {
  const User& u = call.need_user();
  json rigs = lab.rigs ? lab.rigs->list(u) : json::array();
  if (lab.cluster && call.req.find(kHopHeader) == call.req.end()) gather_rigs(lab, call, rigs);
  return reply(call, {{"rigs", std::move(rigs)}});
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
