// The registered rig stations (docs/rig-station.md), for admins: register one (its token is in
// the answer, once: only its hash is kept), list them, revoke one.
#include "lab.h"

#include "maglev/server/auth.h"
#include "maglev/server/station_store.h"

namespace maglev::server {
namespace {

json station_json(Lab& lab, const RigStation& s) {
  json hello = nullptr;
  if (!s.last_hello.empty()) {
    hello = json::parse(s.last_hello, nullptr, false);
    if (hello.is_discarded()) hello = nullptr;
  }
  json j = {{"id", s.id},
          {"name", s.name},
          {"created_at_ms", s.created_at_ms},
          {"revoked_at_ms", s.revoked_at_ms ? json(*s.revoked_at_ms) : json(nullptr)},
          {"last_seen_at_ms", s.last_seen_at_ms ? json(*s.last_seen_at_ms) : json(nullptr)},
          {"last_hello", hello}};
  // online while its link is up (its versions, rigs and round trip); else offline with why the
  // last link ended, or never connected
  const auto link = s.revoked_at_ms ? std::nullopt : lab.station_links.link(s.id);
  if (s.revoked_at_ms) {
    j["state"] = "revoked";
  } else if (link) {
    j["state"] = "online";
    j["connected_at_ms"] = link->connected_at_ms;
    j["protocol"] = link->hello.protocol;
    j["software"] = link->hello.software;
    j["rigs"] = link->hello.rigs;
    j["rtt_ms"] = link->rtt_ms ? json(*link->rtt_ms) : json(nullptr);
  } else {
    const auto [why, at] = lab.station_links.last_disconnect(s.id);
    j["state"] = s.last_seen_at_ms ? "offline" : "never_connected";
    j["reason"] = why.empty() ? json(nullptr) : json(why);
    j["disconnected_at_ms"] = at ? json(at) : json(nullptr);
  }
  return j;
}

Answer list_stations(Lab& lab, Call& call) {
  call.need_role(Role::admin);
  json out = json::array();
  for (const auto& s : lab.store.stations().list_stations()) out.push_back(station_json(lab, s));
  return reply(call, {{"stations", out}});
}

Answer create_station(Lab& lab, Call& call) {
  call.need_role(Role::admin);
  const json body = object_with(parse_body(call.req), {"name"}, "body");
  const std::string name = string_field(body, "name", "body");
  if (const std::string why = check_station_name(name); !why.empty())
    throw HttpError{http::status::bad_request, "body.name = " + echoed(name) + ": " + why};
  const std::string token = "mls_" + new_token();
  std::int64_t id = 0;
  try {
    id = lab.store.stations().create_station(name, token_hash(token), unix_ms());
  } catch (const StoreError& e) {
    if (std::string(e.what()).find("already registered") != std::string::npos)
      throw HttpError{http::status::conflict, "a station named " + name + " is registered already (names are never reused)"};
    throw;
  }
  json j = station_json(lab, *lab.store.stations().find_station(id));
  j["token"] = token;   // shown this once
  auto res = reply(call, j, http::status::created);
  res.set(http::field::cache_control, "no-store");
  return res;
}

Answer revoke_station(Lab& lab, Call& call) {
  call.need_role(Role::admin);
  const auto id = parse_id(call.params.at("id"), "station");
  if (!lab.store.stations().revoke_station(id, unix_ms()))
    throw HttpError{http::status::not_found, "no such station, or it is revoked already"};
  lab.station_links.close(id, "the station's token was revoked");   // its link ends now
  return reply(call, station_json(lab, *lab.store.stations().find_station(id)));
}

}  // namespace

std::vector<Route> station_routes() {
  using v = http::verb;
  return {
      {v::get, "/api/admin/stations", "the registered rig stations (admin)", list_stations},
      {v::post, "/api/admin/stations", "register a rig station: its token is in the answer, once (admin)", create_station},
      {v::delete_, "/api/admin/stations/{id}", "revoke a rig station's token (admin)", revoke_station},
  };
}

}  // namespace maglev::server
