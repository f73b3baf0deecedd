// Request handling of the lab server: the router, authentication and the CSRF checks, and the
// one place where every error becomes an answer. The handlers are in routes/, a file per resource.
#include "maglev/server/api.h"
#include "maglev/server/rig_manager.h"
#include "maglev/server/station_store.h"
#include "maglev/control/version.h"

#include "api_util.h"
#include "routes/lab.h"

#include "maglev/config/experiment.h"
#include "maglev/server/http_client.h"
#include "maglev/server/lti.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace maglev::server {

using nlohmann::json;
namespace fs = std::filesystem;


std::optional<std::string> url_decode(std::string_view text, bool plus_is_space) {
  std::string out;
  out.reserve(text.size());
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '%') {
      if (i + 2 >= text.size()) return std::nullopt;
      auto hex = [](char h) -> int {
        if (h >= '0' && h <= '9') return h - '0';
        if (h >= 'a' && h <= 'f') return h - 'a' + 10;
        if (h >= 'A' && h <= 'F') return h - 'A' + 10;
        return -1;
      };
      const int a = hex(text[i + 1]), b = hex(text[i + 2]);
      if (a < 0 || b < 0) return std::nullopt;
      out += static_cast<char>(a * 16 + b);
      i += 2;
    } else if (c == '+' && plus_is_space) {
      out += ' ';
    } else {
      out += c;
    }
  }
  return out;
}


const std::vector<Route>& App::routes() {
  static const std::vector<Route> table = [] {
    std::vector<Route> all;
    for (auto part : {ops_routes, auth_routes, preset_routes, user_routes, session_routes, run_routes, rig_routes,
                      course_routes, assignment_routes, job_routes, lti_routes, station_routes})
      for (Route& r : part()) all.push_back(std::move(r));
    return all;
  }();
  return table;
}

namespace {

// The method as a metrics label: the known ones, everything else "other" (a label per odd
// method a client sends would grow /metrics without bound).
std::string method_label(const Request& req) {
  switch (req.method()) {
    case http::verb::get: return "GET";
    case http::verb::head: return "HEAD";
    case http::verb::post: return "POST";
    case http::verb::put: return "PUT";
    case http::verb::patch: return "PATCH";
    case http::verb::delete_: return "DELETE";
    case http::verb::options: return "OPTIONS";
    default: return "other";
  }
}

bool state_changing(http::verb m) { return m != http::verb::get && m != http::verb::head && m != http::verb::options; }

// The media type of a Content-Type value, lower case, without parameters.
std::string media_type(std::string_view value) {
  std::string out;
  for (char c : value.substr(0, value.find(';'))) {
    if (c == ' ' || c == '\t') continue;
    out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  }
  return out;
}

// The one place where a domain error's kind becomes an HTTP status (domain_error.h).
http::status http_status(ErrorKind kind) {
  switch (kind) {
    case ErrorKind::invalid: return http::status::bad_request;
    case ErrorKind::forbidden: return http::status::forbidden;
    case ErrorKind::not_found: return http::status::not_found;
    case ErrorKind::conflict: return http::status::conflict;
    case ErrorKind::too_large: return http::status::payload_too_large;
    case ErrorKind::busy: return http::status::too_many_requests;
    case ErrorKind::unavailable: return http::status::service_unavailable;
  }
  return http::status::internal_server_error;
}

// A minimal, prebuilt 500 for when even building an error answer fails (out of memory).
Response last_resort(unsigned version) {
  Response res{http::status::internal_server_error, version};
  res.set(http::field::content_type, "application/json");
  res.keep_alive(false);
  res.body() = "{\"error\":\"internal error; the request was not carried out\",\"status\":500}";
  res.prepare_payload();
  return res;
}

}  // namespace

App::App(Store& store, SessionManager& sessions, const ServerOptions& options, ServerMetrics& metrics)
    : options_(options), lab_(std::make_unique<Lab>(store, sessions, options_, metrics)) {
  init_crypto();
  lab_->device_key = store.server_secret("device_cookie", 32);
  HttpClientOptions http;
  http.insecure_hosts = split_list(options_.lti_insecure_platform_hosts);
  http.private_hosts = split_list(options_.lti_private_hosts);
  lti_ = std::make_unique<LtiTool>(store, options_, std::make_shared<BeastHttpClient>(http));
  lab_->lti = lti_.get();
  try {
    proxies_ = TrustedProxies(options_.trusted_proxies);
  } catch (const std::invalid_argument& e) {
    throw OptionsError(std::string("option trusted_proxies: ") + e.what());
  }
  lab_->platforms_changed = [this] { update_security_policy(); };
  update_security_policy();
}

// The page's own scripts and styles only (the front end sets no inline style), its own API and
// stream (connect-src 'self' covers ws: and wss: to the same host), no plugins, no <base>, forms
// to itself, and frames only as frame_ancestors allows and by the registered LTI platforms (the
// LMS shows the lab in its iframe): their issuers' and authorization endpoints' origins.
void App::update_security_policy() {
  std::vector<std::string> ancestors;
  if (options_.frame_ancestors != "'none'") ancestors.push_back(options_.frame_ancestors);
  for (const auto& p : lab_->store.lti().list_platforms())
    for (const std::string* url : {&p.issuer, &p.auth_endpoint})
      if (const std::string o = url_origin(*url); !o.empty() && std::find(ancestors.begin(), ancestors.end(), o) == ancestors.end())
        ancestors.push_back(o);
  std::string list;
  for (const auto& a : ancestors) list += (list.empty() ? "" : " ") + a;
  const bool none = list.empty();
  auto policy = std::make_shared<const SecurityPolicy>(SecurityPolicy{
      "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
      "font-src 'self'; connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; "
      "frame-ancestors " + (none ? std::string("'none'") : list),
      none});
  std::atomic_store(&security_policy_, std::shared_ptr<const SecurityPolicy>(std::move(policy)));
}

App::~App() = default;

void App::set_grading_jobs(GradingJobs* jobs) { lab_->grading_jobs = jobs; }
void App::set_score_outbox(ScoreOutbox* outbox) { lab_->scores = outbox; }
void App::set_rigs(RigManager* rigs) { lab_->rigs = rigs; }
RigManager* App::rigs() { return lab_->rigs; }
SessionManager& App::sessions() { return lab_->sessions; }
ServerMetrics& App::metrics() { return lab_->metrics; }
LtiTool& App::lti() { return *lti_; }

void App::add_security_headers(Response& res) const {
  const auto policy = std::atomic_load(&security_policy_);
  // A page that needs its own policy (the deep linking answer, which posts to the LMS) sets it.
  if (res.find("Content-Security-Policy") == res.end()) res.set("Content-Security-Policy", policy->header);
  res.set("Referrer-Policy", "same-origin");
  res.set("X-Content-Type-Options", "nosniff");
  if (policy->deny_frames) res.set("X-Frame-Options", "DENY");
  res.set("Cross-Origin-Opener-Policy", "same-origin");
}

ClientInfo App::client_of(const Request& req, const RequestContext& ctx) const {
  std::string_view xff, proto;
  if (auto it = req.find("X-Forwarded-For"); it != req.end()) xff = it->value();
  if (auto it = req.find("X-Forwarded-Proto"); it != req.end()) proto = it->value();
  return resolve_client(proxies_, ctx.peer, xff, proto);
}

void App::authenticate(Call& call) {
  const Request& req = call.req;
  std::string token;
  if (auto it = req.find(http::field::authorization); it != req.end()) {
    std::string_view v = it->value();
    call.bearer = v.substr(0, 7) == "Bearer ";
    if (call.bearer) token = std::string(v.substr(7));
  }
  if (!call.bearer)
    if (auto it = req.find(http::field::cookie); it != req.end()) token = std::string(cookie_value(it->value(), kCookie));
  if (token.empty() || token.size() > 128) return;
  auto t = lab_->store.find_token(token_hash(token), unix_ms());
  if (!t) return;
  call.user = lab_->store.find_user(t->user_id);
  call.token_id = t->id;
  call.token_kind = t->kind;
}

std::vector<std::string> App::create_demo_accounts() {
  std::vector<std::string> lines;
  Store& store = lab_->store;
  if (!options_.demo_accounts || store.count_users() > 0) return lines;
  for (auto [name, role] : {std::pair{"instructor", Role::instructor}, std::pair{"student", Role::student}}) {
    const std::string pw = random_password();
    try {
      store.create_user(name, role, hash_password(pw, options_.hash_cost()), unix_ms());
    } catch (const StoreError&) {
      // Another server on the same database made it first (servers starting together).
      if (store.find_user(std::string(name))) continue;
      throw;
    }
    lines.push_back(std::string("demo ") + to_string(role) + ": user '" + name + "', password '" + pw + "'");
  }
  return lines;
}

Response App::handle(const Request& req, const RequestContext& ctx) {
  Answer a = respond(req, ctx);
  if (a.stream) {
    std::string body;
    try {
      while (a.stream->next(body)) {
      }
    } catch (const std::exception& e) {
      return error_response(req, {http::status::service_unavailable, std::string("the answer broke off: ") + e.what()});
    }
    a.response.body() = std::move(body);
    a.response.prepare_payload();
  }
  return std::move(a.response);
}

Answer App::respond(const Request& req, const RequestContext& ctx) {
  const auto t0 = std::chrono::steady_clock::now();
  Answer answer;
  std::string route_name = "static";
  try {
    Call call{req, ctx, client_of(req, ctx), {}, {}, std::nullopt, nullptr, false, 0, ""};
    auto log_target = [&] { return config::excerpt(std::string_view(req.target().data(), req.target().size()), 200); };
    try {
      answer = dispatch(call);
    } catch (const HttpError& e) {
      answer = error_response(req, e);
    } catch (const config::ConfigError& e) {
      answer = error_response(req, {http::status::bad_request, e.what(), e.to_json()["issues"]});
    } catch (const config::JsonTextError& e) {
      answer = error_response(req, {http::status::bad_request, std::string("invalid JSON: ") + e.what()});
    } catch (const DomainError& e) {
      answer = error_response(req, {http_status(e.kind()), e.what(), nullptr, e.retry_after_s()});
    } catch (const StoreError& e) {
      std::fprintf(stderr, "maglev-lab: storage error on %s: %s\n", log_target().c_str(), config::excerpt(e.what(), 400).c_str());
      answer = error_response(req, {http::status::service_unavailable, "storage error; the request was not carried out", nullptr, 5});
    } catch (const std::bad_alloc&) {
      std::fprintf(stderr, "maglev-lab: out of memory on %s\n", log_target().c_str());
      answer = error_response(req, {http::status::service_unavailable, "out of memory; the request was not carried out", nullptr, 5});
    } catch (const std::exception& e) {
      std::fprintf(stderr, "maglev-lab: internal error on %s: %s\n", log_target().c_str(), config::excerpt(e.what(), 400).c_str());
      answer = error_response(req, {http::status::internal_server_error, "internal error; the request was not carried out"});
    } catch (...) {
      std::fprintf(stderr, "maglev-lab: internal error on %s (not a std::exception)\n", log_target().c_str());
      answer = error_response(req, {http::status::internal_server_error, "internal error; the request was not carried out"});
    }
    if (call.route) route_name = call.route->pattern;
    else if (call.req.target().substr(0, 5) == "/api/") route_name = "unmatched";
  } catch (...) {
    answer = Answer(last_resort(req.version()));
  }
  try {
    add_security_headers(answer.response);
    lab_->metrics.observe_request(method_label(req), route_name, static_cast<int>(answer.response.result_int()),
                             std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  } catch (...) {
    // metrics are best effort; the answer stands
  }
  return answer;
}

bool App::origin_allowed(const Request& req, const ClientInfo& client, std::string_view origin) const {
  if (options_.allowed_origins.empty()) {
    const std::string_view host = req[http::field::host];
    if (host.empty()) return false;
    const std::string own = std::string(client.secure ? "https://" : "http://") + std::string(host);
    // Behind a TLS proxy that did not say so, the page's origin is https: both are its own.
    return origin == own || origin == "https://" + std::string(host) || origin == "http://" + std::string(host);
  }
  std::string_view list = options_.allowed_origins;
  while (!list.empty()) {
    const auto comma = list.find(',');
    std::string_view o = list.substr(0, comma);
    while (!o.empty() && o.front() == ' ') o.remove_prefix(1);
    while (!o.empty() && o.back() == ' ') o.remove_suffix(1);
    if (!o.empty() && o == origin) return true;
    list = comma == std::string_view::npos ? std::string_view{} : list.substr(comma + 1);
  }
  return false;
}

void App::check_cross_site(const Call& call) const {
  const Request& req = call.req;
  if (!state_changing(req.method()) || call.bearer || (call.route && call.route->cross_site)) return;
  // A cross-site page can send a "simple" POST (a form, or fetch without CORS) that carries the
  // cookie where SameSite does not stop it (another host of the same site); it cannot send
  // Content-Type: application/json without a CORS preflight, which this server never grants.
  const bool has_body = !req.body().empty();
  if ((req.method() == http::verb::post || has_body) && !(call.route && call.route->form_post)) {
    const auto it = req.find(http::field::content_type);
    const std::string type = it == req.end() ? "" : media_type(it->value());
    if (type != "application/json")
      throw HttpError{http::status::unsupported_media_type,
                      "a " + std::string(req.method_string()) + " needs Content-Type: application/json" +
                          (type.empty() ? std::string(" (none was given)") : " (not " + echoed(type) + ")")};
  }
  // And the browser says where the request comes from: Origin, or Sec-Fetch-Site.
  if (auto it = req.find(http::field::origin); it != req.end()) {
    if (!origin_allowed(req, call.client, it->value()))
      throw HttpError{http::status::forbidden, "cross-site request refused: Origin " + echoed(it->value(), 80) +
                                                   " is not this server's (allowed_origins)"};
    return;
  }
  if (auto it = req.find("Sec-Fetch-Site"); it != req.end()) {
    const std::string_view site = it->value();
    if (site != "same-origin" && site != "none")
      throw HttpError{http::status::forbidden, "cross-site request refused: Sec-Fetch-Site is " + echoed(site)};
  }
  // Neither header: not a browser (curl, a grading script); nothing to defend against.
}

void App::set_cluster(ClusterMember* cluster) { lab_->cluster = cluster; }
ClusterMember* App::cluster() { return lab_->cluster; }

namespace {

// The {id} of /api/sessions/{id}[/...]: a session id is hex (new_session_id), so anything else
// is no session and never costs a look-up.
std::optional<std::string> session_id_of(std::string_view target) {
  const auto path = target.substr(0, target.find('?'));
  constexpr std::string_view prefix = "/api/sessions/";
  if (path.rfind(prefix, 0) != 0) return std::nullopt;
  const auto rest = path.substr(prefix.size());
  const auto id = rest.substr(0, rest.find('/'));
  if (id.empty() || id.size() > 64) return std::nullopt;
  for (char c : id)
    if (!std::isxdigit(static_cast<unsigned char>(c))) return std::nullopt;
  return std::string(id);
}

}  // namespace

namespace {

// The rig a request is about: /api/rigs/{id}[/...], or POST /api/sessions whose body names a
// rig. A station rig's (rig@station) live on the server holding the station's link; a server's
// own rig's on that server.
std::optional<std::string> rig_of(const Request& req, std::string_view path) {
  std::string rig;
  constexpr std::string_view rigs = "/api/rigs/";
  if (path.rfind(rigs, 0) == 0) {
    const auto rest = path.substr(rigs.size());
    rig = std::string(rest.substr(0, rest.find('/')));
    for (auto at = rig.find("%40"); at != std::string::npos; at = rig.find("%40")) rig.replace(at, 3, "@");
  } else if (path == "/api/sessions" && req.method() == http::verb::post && req.body().find("\"rig\"") != std::string::npos) {
    try {
      const auto body = config::parse_json_text(req.body());
      if (body.is_object() && body.contains("rig") && body["rig"].is_string()) rig = body["rig"].get<std::string>();
    } catch (const std::exception&) {
      return std::nullopt;   // answered here: the parse error names what is wrong
    }
  }
  if (rig.empty() || rig.size() > 200) return std::nullopt;
  return rig;
}

}  // namespace

std::optional<InternalAddress> App::proxy_target(const Request& req) {
  if (!lab_->cluster || req.find(kHopHeader) != req.end()) return std::nullopt;
  const std::string_view target(req.target().data(), req.target().size());
  if (const auto rig = rig_of(req, target.substr(0, target.find('?')))) {
    try {
      const auto at = rig->rfind('@');
      std::optional<ServerRecord> holder;
      if (at != std::string::npos) {
        const std::string station = rig->substr(at + 1);
        if (!check_station_name(station).empty()) return std::nullopt;
        holder = lab_->store.cluster().station_link_holder(station, unix_ms());
      } else if (!lab_->rigs || !lab_->rigs->has(*rig)) {
        holder = lab_->store.cluster().rig_server(*rig, unix_ms());   // another server's own rig
      }
      if (!holder || holder->id == lab_->cluster->id()) return std::nullopt;
      return parse_internal_url(holder->internal_url);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "maglev-lab: cannot look up the server of rig %s: %s\n", config::excerpt(*rig, 200).c_str(),
                   config::excerpt(e.what(), 400).c_str());
      return std::nullopt;
    }
  }
  const auto id = session_id_of(target);
  if (!id || lab_->sessions.find(*id)) return std::nullopt;
  try {
    const auto held = lab_->cluster->held_elsewhere(*id);
    if (!held) return std::nullopt;
    return parse_internal_url(held->internal_url);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "maglev-lab: cannot look up session %s: %s\n", id->c_str(), config::excerpt(e.what(), 400).c_str());
    return std::nullopt;   // answered here: 404 or the ended session
  }
}

bool App::is_session_stream(const Request& req) const {
  const std::string_view target(req.target().data(), req.target().size());
  const auto id = session_id_of(target);
  return id && target.substr(0, target.find('?')) == "/api/sessions/" + *id + "/stream";
}

std::optional<std::string> App::ended_stream(const Request& req, const RequestContext& ctx) {
  try {
    const std::string_view target(req.target().data(), req.target().size());
    const auto id = session_id_of(target);
    if (!id || target.substr(0, target.find('?')) != "/api/sessions/" + *id + "/stream") return std::nullopt;
    const ClientInfo client = client_of(req, ctx);
    if (auto it = req.find(http::field::origin); it != req.end() && !origin_allowed(req, client, it->value()))
      return std::nullopt;
    Call call{req, ctx, client, {}, {}, std::nullopt, nullptr, false, 0, ""};
    authenticate(call);
    if (!call.user) return std::nullopt;
    const auto ended = lab_->store.cluster().ended_session(*id);
    if (!ended || !may_read_data_of(lab_->store, *call.user, ended->owner_id)) return std::nullopt;
    const nlohmann::json event = {{"event", "stopped"},   {"sample", ended->samples_done}, {"outcome", ended->outcome},
                                  {"reason", ended->reason}, {"metrics", nullptr},          {"run_id", ended->run_id}};
    return config::safe_dump({{"type", "events"}, {"events", nlohmann::json::array({event})}});
  } catch (const std::exception& e) {
    std::fprintf(stderr, "maglev-lab: error answering an ended stream: %s\n", config::excerpt(e.what(), 400).c_str());
    return std::nullopt;
  }
}

std::shared_ptr<LabSession> App::authorize_stream(const Request& req, const RequestContext& ctx, Response* refusal) {
  auto refuse = [&](HttpError e) {
    *refusal = error_response(req, e);
    add_security_headers(*refusal);
    return nullptr;
  };
  try {
    const std::string_view target(req.target().data(), req.target().size());
    const auto path = target.substr(0, target.find('?'));
    std::map<std::string, std::string> params;
    if (!match("/api/sessions/{id}/stream", split_path(path), params))
      return refuse({http::status::not_found, "no WebSocket endpoint at " + echoed(path, 80)});
    const ClientInfo client = client_of(req, ctx);
    // Origin: browsers always send it; it must be the server's own or an allowed one.
    if (auto it = req.find(http::field::origin); it != req.end() && !origin_allowed(req, client, it->value()))
      return refuse({http::status::forbidden, "Origin " + echoed(it->value(), 80) + " is not allowed to open a stream"});
    Call call{req, ctx, client, {}, {}, std::nullopt, nullptr, false, 0, ""};
    authenticate(call);
    if (!call.user) return refuse({http::status::unauthorized, "sign in first: no valid session cookie or Bearer token"});
    auto s = lab_->sessions.find(params["id"]);
    if (!s || !may_read_data_of(lab_->store, *call.user, s->owner_id()))
      return refuse({http::status::not_found, "session not found"});
    if (const auto n = s->viewer_count(); n >= static_cast<std::size_t>(options_.max_viewers_per_session))
      return refuse({http::status::too_many_requests,
                     "the session has " + std::to_string(n) + " viewers already (max_viewers_per_session = " +
                         std::to_string(options_.max_viewers_per_session) + ")",
                     nullptr, 5});
    return s;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "maglev-lab: error authorizing a stream: %s\n", config::excerpt(e.what(), 400).c_str());
    return refuse({http::status::service_unavailable, "the stream cannot be opened now", nullptr, 5});
  }
}

bool App::is_station_link(const Request& req) const {
  const std::string_view target(req.target().data(), req.target().size());
  return target.substr(0, target.find('?')) == kStationLinkPath;
}

std::int64_t App::authorize_station(const Request& req, Response* refusal) {
  auto refuse = [&](HttpError e) {
    *refusal = error_response(req, e);
    add_security_headers(*refusal);
    return std::int64_t{0};
  };
  try {
    // Stations are programs, not pages: a browser's request (it always sends Origin) is not one.
    if (req.find(http::field::origin) != req.end())
      return refuse({http::status::forbidden, "the station link is not for browser pages"});
    const auto auth = req.find(http::field::authorization);
    const std::string_view value = auth == req.end() ? std::string_view{} : std::string_view(auth->value());
    if (value.substr(0, 7) != "Bearer " || value.size() > 300)
      return refuse({http::status::unauthorized, "a station signs in with its token: Authorization: Bearer mls_..."});
    const auto station = lab_->store.stations().station_of_token(token_hash(std::string(value.substr(7))));
    if (!station)
      return refuse({http::status::unauthorized, "this station token is not one the lab knows (or it was revoked)"});
    return station->id;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "maglev-lab: error authorizing a station: %s\n", config::excerpt(e.what(), 400).c_str());
    return refuse({http::status::service_unavailable, "the station link cannot be opened now", nullptr, 5});
  }
}

StationRegistry& App::station_links() { return lab_->station_links; }

// The claims' map and their rows change together under station_claims_mutex_ (held across the
// SQL: links come and go rarely): an old link's release, run late on a handler thread, can
// then never delete the row of the newer link that claimed the station meanwhile.
std::optional<std::string> App::claim_station_link(std::int64_t station_id, std::uint64_t* claim) {
  std::lock_guard lock(station_claims_mutex_);
  *claim = ++next_station_claim_;
  station_claims_[station_id] = *claim;
  if (!lab_->cluster) return std::nullopt;
  // A store error comes through: the link is refused for now and the station tries again.
  return lab_->store.cluster().claim_station_link(station_id, lab_->cluster->id(), unix_ms());
}

void App::release_station_link(std::int64_t station_id, std::uint64_t claim) {
  std::lock_guard lock(station_claims_mutex_);
  const auto it = station_claims_.find(station_id);
  if (it == station_claims_.end() || it->second != claim) return;   // a newer link holds it
  station_claims_.erase(it);
  if (!lab_->cluster) return;
  try {
    lab_->store.cluster().release_station_link(station_id, lab_->cluster->id());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "maglev-lab: cannot release station %lld's link: %s\n", static_cast<long long>(station_id),
                 config::excerpt(e.what(), 400).c_str());
  }
}

std::string App::station_name(std::int64_t station_id) {
  try {
    const auto s = lab_->store.stations().find_station(station_id);
    return s ? s->name : std::string();
  } catch (const std::exception&) {
    return "";
  }
}

bool App::station_live(std::int64_t station_id) {
  try {
    const auto s = lab_->store.stations().find_station(station_id);
    return s && !s->revoked_at_ms;
  } catch (const std::exception&) {
    return true;   // the database is busy: the link stands, the next ping asks again
  }
}

void App::station_seen(std::int64_t station_id, const std::string& hello_text) {
  try {
    lab_->store.stations().station_seen(station_id, hello_text, unix_ms());
  } catch (const std::exception& e) {   // the link stands without the record
    std::fprintf(stderr, "maglev-lab: could not record station %lld's link: %s\n", static_cast<long long>(station_id),
                 config::excerpt(e.what(), 300).c_str());
  }
}

Answer App::dispatch(Call& call) {
  const Request& req = call.req;
  // The network layer refuses longer targets (414) before they get here; callers without one
  // (tests, the fuzzer) meet the same limit.
  if (static_cast<std::int64_t>(req.target().size()) > options_.max_target_bytes)
    throw HttpError{http::status::uri_too_long, "request target longer than " + std::to_string(options_.max_target_bytes) +
                                                    " bytes (max_target_bytes)"};
  const std::string target(req.target());
  const auto qpos = target.find('?');
  const auto raw_path = target.substr(0, qpos);
  if (qpos != std::string::npos) call.query = parse_query(std::string_view(target).substr(qpos + 1));
  auto decoded = url_decode(raw_path, false);
  if (!decoded) throw HttpError{http::status::bad_request, "request path: malformed percent escape"};
  if (const auto bad = config::invalid_utf8_at(*decoded); bad != std::string::npos)
    throw HttpError{http::status::bad_request, "request path: not valid UTF-8 (byte " + std::to_string(bad) + ")"};
  for (char c : *decoded)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7F)
      throw HttpError{http::status::bad_request, "request path: holds a control character"};
  const std::string& path = *decoded;
  const auto segs = split_path(path);

  const bool api = path == "/healthz" || path == "/metrics" || path.rfind("/api/", 0) == 0 || path == "/api" ||
                   path.rfind("/lti/", 0) == 0;
  if (api) {
    bool path_known = false;
    for (const auto& r : routes()) {
      std::map<std::string, std::string> params;
      if (!match(r.pattern, segs, params)) continue;
      path_known = true;
      if (r.method != req.method()) continue;
      call.route = &r;
      call.params = std::move(params);
      break;
    }
    if (!call.route) {
      if (path_known)
        throw HttpError{http::status::method_not_allowed,
                        echoed(req.method_string(), 20) + " is not allowed on " + echoed(path, 80)};
      throw HttpError{http::status::not_found, "no API route " + echoed(path, 80)};
    }
    authenticate(call);
    check_cross_site(call);
  }

  if (!call.route) return static_file(*lab_, call, path, segs);
  return call.route->handler(*lab_, call);
}

}  // namespace maglev::server
