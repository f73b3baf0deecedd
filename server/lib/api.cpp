// Request handling of the lab server: routing, authentication, and every endpoint.
#include "maglev/server/api.h"

#include "api_util.h"
#include "trace_export.h"

#include "maglev/config/controller_schema.h"
#include "maglev/config/experiment.h"
#include "maglev/control/lqr_integral_observer.h"
#include "maglev/control/state_feedback.h"
#include "maglev/server/rig_manager.h"

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#ifndef MAGLEV_VERSION
#define MAGLEV_VERSION "0.0.0"
#endif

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
  using v = http::verb;
  static const std::vector<Route> r = {
      {v::get, "/healthz", "liveness and database check"},
      {v::get, "/metrics", "Prometheus metrics"},
      {v::get, "/api/openapi.json", "this API's OpenAPI 3 document"},
      {v::get, "/api/version", "software version"},
      {v::post, "/api/login", "sign in: sets the HttpOnly session cookie"},
      {v::post, "/api/logout", "sign out: revokes the session cookie (?all=1: every cookie and token of the user)"},
      {v::get, "/api/me", "the signed-in user"},
      {v::post, "/api/tokens", "create a Bearer token for scripts"},
      {v::get, "/api/tokens", "the caller's live cookies and tokens"},
      {v::delete_, "/api/tokens/{id}", "revoke one of the caller's cookies or tokens"},
      {v::get, "/api/presets", "presets with their parameters and paper designs"},
      {v::post, "/api/controllers/preview", "a controller's resulting gains and closed-loop poles, before running"},
      {v::get, "/api/users", "list users (admin)"},
      {v::post, "/api/users", "create a user (admin)"},
      {v::post, "/api/sessions", "create a real-time session from an experiment document"},
      {v::get, "/api/sessions", "the caller's live sessions"},
      {v::get, "/api/sessions/{id}", "a session's state"},
      {v::post, "/api/sessions/{id}/start", "start a created session"},
      {v::post, "/api/sessions/{id}/pause", "pause a running session"},
      {v::post, "/api/sessions/{id}/resume", "resume a paused session"},
      {v::post, "/api/sessions/{id}/stop", "stop a session"},
      {v::post, "/api/sessions/{id}/changes", "change the reference or the controller's parameters live"},
      {v::get, "/api/sessions/{id}/stream", "WebSocket stream of samples and events"},
      {v::get, "/api/runs", "stored runs (filter, sort, page)"},
      {v::get, "/api/runs/{id}", "a stored run with its document and changes"},
      {v::delete_, "/api/runs/{id}", "delete one of your runs"},
      {v::get, "/api/runs/{id}/trace.csv", "a run's full-rate trace as CSV"},
      {v::get, "/api/runs/{id}/trace.json", "a run's full-rate trace as JSON columns"},
      {v::post, "/api/runs/{id}/replay", "re-run the stored document in batch and compare bit for bit"},
      // physical rigs and their queues (rig_api.cpp)
      {v::get, "/api/rigs", "the physical rigs: state, queue, your position and wait"},
      {v::get, "/api/rigs/{id}", "one physical rig"},
      {v::post, "/api/rigs/{id}/queue", "join the rig's queue (granted at once when it is free)"},
      {v::delete_, "/api/rigs/{id}/queue", "leave the rig's queue, or give up its slot"},
      {v::post, "/api/rigs/{id}/end-slot", "end the holder's slot (instructor)"},
      {v::post, "/api/rigs/{id}/service", "take the rig out of service or back into it (instructor)"},
      // courses, assignments, grading (course_api.cpp)
      {v::post, "/api/courses", "create a course (instructor)"},
      {v::get, "/api/courses", "courses: an instructor's own (admin: all), a student's enrolled"},
      {v::post, "/api/courses/join", "join a course with its join code (student)"},
      {v::get, "/api/courses/{id}", "a course (with its students for its instructor)"},
      {v::patch, "/api/courses/{id}", "rename a course (its instructor)"},
      {v::post, "/api/courses/{id}/join-code", "rotate a course's join code (its instructor)"},
      {v::post, "/api/courses/{id}/students", "enrol students by user name (its instructor)"},
      {v::delete_, "/api/courses/{id}/students/{user_id}", "remove a student from a course (its instructor)"},
      {v::get, "/api/courses/{id}/students/{user_id}/runs", "every run of a student of the course (its instructor)"},
      {v::get, "/api/courses/{id}/students/{user_id}/submissions", "a student's submissions in the course (its instructor)"},
      {v::post, "/api/courses/{id}/assignments", "create an assignment (its instructor)"},
      {v::get, "/api/courses/{id}/assignments", "a course's assignments"},
      {v::get, "/api/assignments/{id}", "an assignment (students: without the hidden plants)"},
      {v::put, "/api/assignments/{id}", "change an assignment; a new spec bumps rubric_version (its instructor)"},
      {v::delete_, "/api/assignments/{id}", "delete an assignment with its submissions (its instructor)"},
      {v::post, "/api/assignments/{id}/submissions", "submit a controller for grading (enrolled student)"},
      {v::get, "/api/assignments/{id}/submissions", "submissions: all (instructor), own (student)"},
      {v::post, "/api/assignments/{id}/regrade", "regrade every submission on the current spec (its instructor)"},
      {v::get, "/api/assignments/{id}/grades.csv", "gradebook export for Moodle or Canvas (its instructor)"},
      {v::get, "/api/submissions/{id}", "a submission with its grade"},
      {v::post, "/api/submissions/{id}/override", "override a grade with a comment (its instructor)"},
      {v::get, "/api/jobs/{id}", "a grading job's status and progress"},
  };
  return r;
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

// A minimal, prebuilt 500 for when even building an error answer fails (out of memory).
Response last_resort(unsigned version) {
  Response res{http::status::internal_server_error, version};
  res.set(http::field::content_type, "application/json");
  res.keep_alive(false);
  res.body() = "{\"error\":\"internal error; the request was not carried out\",\"status\":500}";
  res.prepare_payload();
  return res;
}

// Counts a replay running for as long as it lives; refuses past the limit.
class ReplaySlot {
 public:
  ReplaySlot(std::atomic<int>& running, int limit) : running_(running) {
    if (running_.fetch_add(1) >= limit) {
      running_.fetch_sub(1);
      throw HttpError{http::status::too_many_requests,
                      "the server computes " + std::to_string(limit) +
                          " replay(s) at once (max_concurrent_replays); try again in a moment",
                      nullptr, 2};
    }
  }
  ~ReplaySlot() { running_.fetch_sub(1); }
  ReplaySlot(const ReplaySlot&) = delete;
  ReplaySlot& operator=(const ReplaySlot&) = delete;

 private:
  std::atomic<int>& running_;
};

std::string cookie_header(const std::string& token, long max_age_s, bool secure) {
  return std::string(kCookie) + "=" + token + "; Path=/; HttpOnly; SameSite=Strict; Max-Age=" + std::to_string(max_age_s) +
         (secure ? "; Secure" : "");
}

// The device cookie (auth.h): sent back only to the sign-in route, kept a year.
constexpr const char* kDeviceCookie = "maglev_device";
std::string device_cookie_header(const std::string& value, bool secure) {
  return std::string(kDeviceCookie) + "=" + value + "; Path=/api/login; HttpOnly; SameSite=Strict; Max-Age=" +
         std::to_string(365L * 86400) + (secure ? "; Secure" : "");
}

int retry_after(double wait_s) { return std::max(1, static_cast<int>(std::ceil(wait_s))); }

}  // namespace

App::App(Store& store, SessionManager& sessions, const ServerOptions& options, ServerMetrics& metrics)
    : store_(store), sessions_(sessions), options_(options), metrics_(metrics) {
  init_crypto();
  device_key_ = store_.server_secret("device_cookie", 32);
  try {
    proxies_ = TrustedProxies(options_.trusted_proxies);
  } catch (const std::invalid_argument& e) {
    throw OptionsError(std::string("option trusted_proxies: ") + e.what());
  }
  // The page's own scripts and styles only (the front end sets no inline style), its own API
  // and stream (connect-src 'self' covers ws: and wss: to the same host), no plugins, no
  // <base>, forms to itself, and frames only as frame_ancestors allows.
  security_policy_ = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
                     "font-src 'self'; connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; "
                     "frame-ancestors " + options_.frame_ancestors;
}

void App::add_security_headers(Response& res) const {
  res.set("Content-Security-Policy", security_policy_);
  res.set("Referrer-Policy", "same-origin");
  res.set("X-Content-Type-Options", "nosniff");
  if (options_.frame_ancestors == "'none'") res.set("X-Frame-Options", "DENY");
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
  auto t = store_.find_token(token_hash(token), unix_ms());
  if (!t) return;
  call.user = store_.find_user(t->user_id);
  call.token_id = t->id;
  call.token_kind = t->kind;
}

std::vector<std::string> App::create_demo_accounts() {
  std::vector<std::string> lines;
  if (!options_.demo_accounts || store_.count_users() > 0) return lines;
  for (auto [name, role] : {std::pair{"instructor", Role::instructor}, std::pair{"student", Role::student}}) {
    const std::string pw = random_password();
    store_.create_user(name, role, hash_password(pw, options_.hash_cost()), unix_ms());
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
    } catch (const SessionError& e) {
      answer = error_response(req, {static_cast<http::status>(e.status()), e.what(), nullptr, e.retry_after_s()});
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
    metrics_.observe_request(method_label(req), route_name, static_cast<int>(answer.response.result_int()),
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
  if (req.method() == http::verb::post || has_body) {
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
    auto s = sessions_.find(params["id"]);
    if (!s || (s->owner_id() != call.user->id && !can_read_all(*call.user)))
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

Response App::sign_in(Call& call, bool cookie) {
  const Request& req = call.req;
  const json body = object_with(parse_body(req), {"username", "password"}, "body");
  const std::string name = string_field(body, "username", "body");
  const std::string pw = string_field(body, "password", "body");
  if (pw.size() > 1024) throw HttpError{http::status::bad_request, "body.password: at most 1024 bytes"};
  const auto now = std::chrono::steady_clock::now();
  const bool possible_name = check_username_rules(name).empty();
  // Failures slow down further tries per (user name, address) and per address, never per user
  // name alone: an attacker elsewhere cannot lock the user out. A browser that signed in as this
  // user before (a valid device cookie) is throttled on its own failures only: guesses from the
  // same address cannot hold it back either (docs/security.md).
  std::string device_nonce;
  if (possible_name)
    if (auto it = req.find(http::field::cookie); it != req.end())
      device_nonce = device_cookie_nonce(device_key_, cookie_value(it->value(), kDeviceCookie), name);
  const bool known_device = !device_nonce.empty();
  const std::string address_key = "addr\n" + call.client.key;
  const std::string pair_key = known_device ? "device\n" + device_nonce : "pair\n" + name + "\n" + call.client.key;
  const double wait = std::max(known_device ? 0.0 : sign_in_throttle_.wait_s(address_key, now),
                               possible_name ? sign_in_throttle_.wait_s(pair_key, now) : 0.0);
  if (wait > 0)
    throw HttpError{http::status::too_many_requests,
                    std::string(known_device ? "too many failed sign-ins from this browser"
                                             : "too many failed sign-ins from your address") +
                        (possible_name ? " for this user" : "") + "; try again in " + std::to_string(retry_after(wait)) + " s",
                    nullptr, retry_after(wait)};
  const FailureThrottle::Policy pair_policy{options_.login_free_failures, options_.login_max_delay_s};
  const FailureThrottle::Policy address_policy{options_.login_free_failures_per_address, options_.login_max_delay_s};
  std::optional<User> user;
  bool ok = false;
  if (possible_name) {
    user = store_.find_user(name);
    if (user) ok = verify_password(user->password_hash, pw);
    else verify_dummy_password(pw, options_.hash_cost());   // as slow as a real check
  }
  if (!ok) {
    if (!known_device) sign_in_throttle_.failed(address_key, address_policy, now);
    if (possible_name) sign_in_throttle_.failed(pair_key, pair_policy, now);
    throw HttpError{http::status::unauthorized, "user name or password is wrong"};
  }
  sign_in_throttle_.succeeded(pair_key);
  const std::int64_t now_ms = unix_ms();
  store_.purge_expired_tokens(now_ms);   // expired tokens are never found; this keeps the table small
  if (!cookie && store_.count_tokens(user->id, "api", now_ms) >= options_.max_api_tokens_per_user)
    throw HttpError{http::status::too_many_requests,
                    "you hold " + std::to_string(options_.max_api_tokens_per_user) +
                        " API tokens already (max_api_tokens_per_user); revoke one first (GET /api/tokens, DELETE "
                        "/api/tokens/{id})"};
  // A new browser sign-in ends the oldest past the cap.
  if (cookie) store_.trim_tokens(user->id, "session", options_.max_sign_ins_per_user - 1, now_ms);
  const std::string token = new_token();
  const std::int64_t expires = now_ms + static_cast<std::int64_t>(options_.token_lifetime_s * 1000);
  Token t{user->id, cookie ? "session" : "api", expires, now_ms, 0};
  const auto id = store_.create_token(token_hash(token), t);
  if (cookie) {
    auto res = json_response(req, http::status::ok, {{"user", user_json(*user)}, {"expires_at_ms", expires}, {"token_id", id}});
    res.insert(http::field::set_cookie, cookie_header(token, static_cast<long>(options_.token_lifetime_s), call.client.secure));
    res.insert(http::field::set_cookie, device_cookie_header(make_device_cookie(device_key_, user->username), call.client.secure));
    return res;
  }
  return json_response(req, http::status::created,
                       {{"token", token}, {"id", id}, {"expires_at_ms", expires}, {"user", user_json(*user)}});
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

  const bool api = path == "/healthz" || path == "/metrics" || path.rfind("/api/", 0) == 0 || path == "/api";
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

  using v = http::verb;
  const std::string pat = call.route ? call.route->pattern : "";
  const auto m = req.method();

  if (!call.route) {  // static files of the front end
    if (m != v::get && m != v::head) throw HttpError{http::status::method_not_allowed, "static files: only GET"};
    for (const auto& s : segs)
      if (s == ".." || s == "." || s.find('\\') != std::string::npos)
        throw HttpError{http::status::bad_request, "request path: " + echoed(s) + " segments are not allowed"};
    fs::path root = options_.web_root;
    fs::path file = root;
    for (const auto& s : segs) file /= s;
    std::error_code ec;
    if (segs.empty() || fs::is_directory(file, ec)) file /= "index.html";
    const auto canon_root = fs::weakly_canonical(root, ec);
    const auto canon = fs::weakly_canonical(file, ec);
    const auto rel = canon.lexically_relative(canon_root);
    if (ec || rel.empty() || *rel.begin() == "..")
      throw HttpError{http::status::not_found, "not found: " + echoed(path, 80)};
    std::ifstream in(canon, std::ios::binary);
    if (!in) {
      if (segs.empty())
        return make_response(req, http::status::ok,
                             "<!doctype html><title>maglev-lab</title><h1>maglev-lab</h1><p>The front end is not "
                             "built (web/dist is missing). The API is at <a href=\"/api/openapi.json\">/api/openapi.json</a>.</p>",
                             "text/html; charset=utf-8");
      throw HttpError{http::status::not_found, "not found: " + echoed(path, 80)};
    }
    std::ostringstream body;
    body << in.rdbuf();
    auto res = make_response(req, http::status::ok, body.str(), mime_type(canon));
    res.set(http::field::cache_control, canon.filename() == "index.html" ? "no-cache" : "public, max-age=3600");
    return res;
  }

  if (pat == "/healthz") {
    const int version = store_.schema_version();
    return json_response(req, http::status::ok, {{"status", "ok"}, {"version", MAGLEV_VERSION}, {"schema_version", version}});
  }
  if (pat == "/metrics") return make_response(req, http::status::ok, metrics_.prometheus_text(), "text/plain; version=0.0.4");
  if (pat == "/api/openapi.json") return json_response(req, http::status::ok, openapi_document());
  if (pat == "/api/version") return json_response(req, http::status::ok, {{"version", MAGLEV_VERSION}});

  if (pat == "/api/login") return sign_in(call, true);
  if (pat == "/api/tokens" && m == v::post && !call.user) return sign_in(call, false);
  if (pat == "/api/tokens" && m == v::post) {
    const User& u = call.need_user();
    if (!req.body().empty()) object_with(parse_body(req), {}, "body");
    const std::int64_t now_ms = unix_ms();
    if (store_.count_tokens(u.id, "api", now_ms) >= options_.max_api_tokens_per_user)
      throw HttpError{http::status::too_many_requests,
                      "you hold " + std::to_string(options_.max_api_tokens_per_user) +
                          " API tokens already (max_api_tokens_per_user); revoke one first (DELETE /api/tokens/{id})"};
    const std::string token = new_token();
    const std::int64_t expires = now_ms + static_cast<std::int64_t>(options_.token_lifetime_s * 1000);
    const auto id = store_.create_token(token_hash(token), {u.id, "api", expires, now_ms, 0});
    return json_response(req, http::status::created,
                         {{"token", token}, {"id", id}, {"expires_at_ms", expires}, {"user", user_json(u)}});
  }
  if (pat == "/api/tokens") {   // GET
    const User& u = call.need_user();
    json out = json::array();
    for (const auto& t : store_.list_tokens(u.id, unix_ms()))
      out.push_back({{"id", t.id}, {"kind", t.kind}, {"created_at_ms", t.created_at_ms}, {"expires_at_ms", t.expires_at_ms},
                     {"current", t.id == call.token_id}});
    return json_response(req, http::status::ok, {{"tokens", out}});
  }
  if (pat == "/api/tokens/{id}") {   // DELETE
    const User& u = call.need_user();
    const auto id = parse_id(call.params["id"], "token");
    if (!store_.delete_user_token(u.id, id)) throw HttpError{http::status::not_found, "token not found"};
    auto res = json_response(req, http::status::ok, {{"revoked", id}});
    if (id == call.token_id && call.token_kind == "session")
      res.set(http::field::set_cookie, cookie_header("", 0, call.client.secure));
    return res;
  }
  if (pat == "/api/logout") {
    bool everywhere = false;
    for (const auto& [k, val] : call.query) {
      if (k != "all") throw HttpError{http::status::bad_request, "query " + config::excerpt(k) + ": unknown parameter (accepted: all)"};
      if (val != "1" && val != "true" && val != "0" && val != "false")
        throw HttpError{http::status::bad_request, "query all = " + echoed(val) + ": must be 1 or 0"};
      everywhere = val == "1" || val == "true";
    }
    json out = {{"signed_out", true}};
    if (everywhere) {
      // Every cookie and token of the user, wherever it was made.
      const User& u = call.need_user();
      out["revoked"] = store_.delete_user_tokens(u.id);
    } else if (call.token_id != 0) {
      store_.delete_user_token(call.user->id, call.token_id);
      out["revoked"] = 1;
    }
    auto res = json_response(req, http::status::ok, out);
    res.set(http::field::set_cookie, cookie_header("", 0, call.client.secure));
    return res;
  }
  if (pat == "/api/me") return json_response(req, http::status::ok, user_json(call.need_user()));

  if (pat == "/api/presets") {
    call.need_user();
    json out = json::array();
    for (const char* p : {"cauca-lowcost", "ecp-730", "quanser-maglev"}) {
      auto model = control::make_nominal_model(p);
      json params = json::array();
      for (const auto& s : model->parameter_specs())
        params.push_back({{"name", s.name}, {"value", model->get(s.name)}, {"unit", s.unit}, {"min", s.min}, {"max", s.max},
                          {"description", s.description}});
      json extra = json::array();
      const auto sim_options = sim::parse_options();   // kept alive: the loop reads into it
      for (const auto& e : sim_options.extra_plant_parameters.at(p))
        extra.push_back({{"name", e.name}, {"min", e.min}, {"max", e.max}, {"description", e.description}});
      out.push_back({{"preset", p},
                     {"operating_gap_m", model->operating_gap_m()},
                     {"input", {{"min", model->input_min()}, {"max", model->input_max()}, {"unit", model->input_unit()}}},
                     {"parameters", params},
                     {"simulation_parameters", extra},
                     {"designs", config::paper_designs(p)},
                     // every controller type with its parameters' limits: the table parse_controller reads
                     {"controllers", config::controller_schema(*model)}});
    }
    return json_response(req, http::status::ok, {{"presets", out}, {"min_sample_time_s", config::kMinSampleTime_s},
                                                 {"max_sample_time_s", config::kMaxSampleTime_s},
                                                 {"max_session_s", options_.max_session_s}});
  }

  if (pat == "/api/controllers/preview") {
    call.need_user();
    const json body = object_with(parse_body(req), {"plant", "controller", "sample_time_s"}, "body");
    json doc = {{"controller", body.value("controller", json())},
                {"reference", {{"type", "constant"}}},
                {"sample_time_s", body.value("sample_time_s", json(0.001))}};
    doc["duration_s"] = doc["sample_time_s"];
    doc["plant"] = body.contains("plant") && body["plant"].is_object() && body["plant"].contains("preset")
                       ? json{{"preset", body["plant"]["preset"]}}
                       : body.value("plant", json());
    const auto ex = config::parse_experiment(doc, sim::parse_options());   // paths as in a document
    auto poles = [](const control::ComplexVector& p) {
      json out = json::array();
      for (Eigen::Index i = 0; i < p.size(); ++i) out.push_back({p[i].real(), p[i].imag()});
      return out;
    };
    auto row = [](const control::Matrix& gains) {
      json out = json::array();
      for (Eigen::Index i = 0; i < gains.size(); ++i) out.push_back(gains.data()[i]);
      return out;
    };
    json design = nullptr;
    if (auto* c = dynamic_cast<const control::LqrIntegralObserverController*>(ex.controller.get())) {
      const auto& d = c->design();
      design = {{"K", row(d.K)}, {"closed_loop_poles", poles(d.closed_loop_poles)}, {"observer_gain_L", row(d.L)},
                {"observer_poles", poles(d.observer_poles)}, {"operating_gap_m", d.operating_gap_m}, {"u_eq", d.u_eq},
                {"K_order", "gap-first augmented state, integral last"}};
    } else if (auto* f = dynamic_cast<const control::StateFeedbackController*>(ex.controller.get())) {
      const auto& d = f->design();
      design = {{"K", row(d.K)}, {"closed_loop_poles", poles(d.closed_loop_poles)},
                {"operating_gap_m", d.operating_gap_m}, {"u_eq", d.u_eq}, {"K_order", "gap-first state"}};
    } else if (ex.document["controller"]["parameters"].contains("k1") && ex.controller_model->preset() == "ecp-730") {
      // Feedback linearization: the linearized loop's error obeys s² + k2 s + k1, the observer's
      // s² + (h1 + c1) s + (h1 c1 + h2) (docs/controllers.md).
      const json& cp = ex.document["controller"]["parameters"];
      auto quadratic = [](double b, double c0) {
        const double disc = b * b - 4.0 * c0;
        json out = json::array();
        if (disc >= 0) {
          out.push_back({(-b - std::sqrt(disc)) / 2.0, 0.0});
          out.push_back({(-b + std::sqrt(disc)) / 2.0, 0.0});
        } else {
          out.push_back({-b / 2.0, std::sqrt(-disc) / 2.0});
          out.push_back({-b / 2.0, -std::sqrt(-disc) / 2.0});
        }
        return out;
      };
      const double c1 = ex.controller_model->get("c1_per_s");
      const double k1 = cp["k1"], k2 = cp["k2"], h1 = cp["h1"], h2 = cp["h2"];
      design = {{"K", {k1, k2}}, {"closed_loop_poles", quadratic(k2, k1)},
                {"observer_poles", quadratic(h1 + c1, h1 * c1 + h2)}, {"observer_gain_L", {h1, h2}},
                {"K_order", "outer loop (k1 on the gap error, k2 on the velocity) of the linearized loop"}};
    }
    return json_response(req, http::status::ok, {{"controller", ex.document["controller"]},
                                                 {"output_min", ex.controller->output_min()},
                                                 {"output_max", ex.controller->output_max()},
                                                 {"design", design}});
  }

  if (pat == "/api/users") {
    call.need_role(Role::admin);
    if (m == v::get) {
      json out = json::array();
      for (const auto& u : store_.list_users()) out.push_back(user_json(u));
      return json_response(req, http::status::ok, {{"users", out}});
    }
    const json body = object_with(parse_body(req), {"username", "password", "role"}, "body");
    const std::string name = string_field(body, "username", "body");
    const std::string pw = string_field(body, "password", "body");
    const std::string role_text = string_field(body, "role", "body");
    if (auto e = check_username_rules(name); !e.empty()) throw HttpError{http::status::bad_request, "body.username: " + e};
    if (auto e = check_password_rules(pw); !e.empty()) throw HttpError{http::status::bad_request, "body.password: " + e};
    auto role = parse_role(role_text);
    if (!role) throw HttpError{http::status::bad_request, "body.role = " + echoed(role_text) + ": must be student, instructor or admin"};
    if (store_.find_user(name)) throw HttpError{http::status::conflict, "body.username: '" + name + "' is taken"};
    const auto id = store_.create_user(name, *role, hash_password(pw, options_.hash_cost()), unix_ms());
    return json_response(req, http::status::created, user_json(*store_.find_user(id)));
  }

  // ---- sessions
  if (pat == "/api/sessions" && m == v::post) {
    const User& u = call.need_user();
    json body = parse_body(req);
    bool start = false;
    json document = body;
    std::string rig;
    if (body.is_object() && body.contains("experiment")) {
      object_with(body, {"experiment", "start", "rig"}, "body");
      document = body["experiment"];
      if (body.contains("start")) {
        if (!body["start"].is_boolean()) throw HttpError{http::status::bad_request, "body.start: must be true or false"};
        start = body["start"].get<bool>();
      }
      if (body.contains("rig")) rig = string_field(body, "rig", "body");
    }
    std::shared_ptr<LabSession> s;
    if (rig.empty() || rig.rfind("sim:", 0) == 0) {
      s = sessions_.create(u, document, start);
    } else {
      if (!rigs_) throw HttpError{http::status::not_found, "body.rig = " + echoed(rig) + ": this server has no physical rig"};
      s = rigs_->create_session(u, rig, document, start);
    }
    auto res = json_response(req, http::status::created, s->status());
    res.set(http::field::location, "/api/sessions/" + s->id());
    return res;
  }
  if (pat == "/api/sessions") {
    const User& u = call.need_user();
    json out = json::array();
    for (auto& s : sessions_.list(u.role == Role::student ? std::optional(u.id) : std::nullopt)) out.push_back(s->status());
    return json_response(req, http::status::ok, {{"sessions", out}});
  }
  if (pat.rfind("/api/sessions/{id}", 0) == 0) {
    const User& u = call.need_user();
    auto s = sessions_.find(call.params["id"]);
    const bool mine = s && s->owner_id() == u.id;
    if (!s || (!mine && !can_read_all(u))) throw HttpError{http::status::not_found, "session not found"};
    if (pat == "/api/sessions/{id}") return json_response(req, http::status::ok, s->status());
    if (pat == "/api/sessions/{id}/stream")
      throw HttpError{http::status::upgrade_required, "this endpoint is a WebSocket: send an Upgrade request"};
    if (!mine && u.role != Role::admin) throw HttpError{http::status::forbidden, "only the session's owner can control it"};
    if (pat == "/api/sessions/{id}/changes") {
      json out = sessions_.change(*s, parse_body(req));
      return json_response(req, http::status::ok, out);
    }
    if (!req.body().empty()) object_with(parse_body(req), {}, "body");
    if (pat == "/api/sessions/{id}/stop") return json_response(req, http::status::ok, sessions_.stop(*s));
    if (pat == "/api/sessions/{id}/start") sessions_.start(*s);
    else if (pat == "/api/sessions/{id}/pause") sessions_.pause(*s);
    else if (pat == "/api/sessions/{id}/resume") sessions_.resume(*s);
    return json_response(req, http::status::ok, s->status());
  }

  // ---- runs
  if (pat == "/api/runs") {
    const User& u = call.need_user();
    RunQuery q;
    for (const auto& param : call.query) {
      const std::string& k = param.first;   // not a structured binding: the lambda below uses it
      const std::string& val = param.second;
      auto int_param = [&](std::int64_t lo, std::int64_t hi) {
        std::int64_t x = 0;
        size_t used = 0;
        try {
          x = std::stoll(val, &used);
        } catch (...) {
          used = 0;
        }
        if (used != val.size() || val.empty() || x < lo || x > hi)
          throw HttpError{http::status::bad_request, "query " + config::excerpt(k) + " = " + echoed(val) + ": must be an integer in [" +
                                                         std::to_string(lo) + ", " + std::to_string(hi) + "]"};
        return x;
      };
      if (k == "preset") q.preset = val;
      else if (k == "controller_type") q.controller_type = val;
      else if (k == "outcome") q.outcome = val;
      else if (k == "owner") {
        if (u.role == Role::student) throw HttpError{http::status::forbidden, "query owner: students see only their own runs"};
        auto owner = store_.find_user(val);
        if (!owner) return json_response(req, http::status::ok, {{"runs", json::array()}, {"total", 0}});
        q.owner_id = owner->id;
      } else if (k == "sort") q.sort = val;
      else if (k == "order") {
        if (val != "asc" && val != "desc") throw HttpError{http::status::bad_request, "query order = " + echoed(val) + ": must be asc or desc"};
        q.descending = val == "desc";
      } else if (k == "limit") q.limit = int_param(1, 1000);
      else if (k == "offset") q.offset = int_param(0, std::int64_t{1} << 40);
      else if (k == "started_after_ms") q.started_after_ms = int_param(0, std::int64_t{1} << 50);
      else if (k == "started_before_ms") q.started_before_ms = int_param(0, std::int64_t{1} << 50);
      else
        throw HttpError{http::status::bad_request, "query " + config::excerpt(k) + ": unknown parameter (accepted: preset, controller_type, "
                                                              "outcome, owner, sort, order, limit, offset, started_after_ms, started_before_ms)"};
    }
    if (u.role == Role::student) q.owner_id = u.id;
    RunPage page;
    try {
      page = store_.list_runs(q);
    } catch (const StoreError& e) {
      throw HttpError{http::status::bad_request, std::string("query sort: ") + e.what()};
    }
    json out = json::array();
    for (const auto& r : page.runs) out.push_back(run_summary_json(r));
    return json_response(req, http::status::ok, {{"runs", out}, {"total", page.total}, {"limit", q.limit}, {"offset", q.offset}});
  }
  if (pat.rfind("/api/runs/{id}", 0) == 0) {
    const User& u = call.need_user();
    const auto id = parse_id(call.params["id"], "run");
    auto run = store_.get_run(id);
    const bool mine = run && run->summary.owner_id == u.id;
    if (!run || (!mine && !can_read_all(u))) throw HttpError{http::status::not_found, "run not found"};
    if (pat == "/api/runs/{id}" && m == v::get) {
      json j = run_summary_json(run->summary);
      j["document"] = run->document;
      j["columns"] = run->columns;
      json changes = json::array();
      for (const auto& c : run->changes) changes.push_back({{"sample", c.sample}, {"at_ms", c.at_ms}, {"change", c.change}});
      j["changes"] = changes;
      return json_response(req, http::status::ok, j);
    }
    if (m == v::delete_) {
      if (!mine && u.role != Role::admin) throw HttpError{http::status::forbidden, "only the run's owner can delete it"};
      if (run->summary.outcome == "running") throw HttpError{http::status::conflict, "the run's session is still live; stop it first"};
      store_.delete_run(id);
      return json_response(req, http::status::ok, {{"deleted", id}});
    }
    if (pat == "/api/runs/{id}/trace.csv" || pat == "/api/runs/{id}/trace.json") {
      // Streamed from the store a chunk at a time (trace_export.h): flat memory at any length.
      const bool csv = pat == "/api/runs/{id}/trace.csv";
      Answer a;
      a.response = make_response(req, http::status::ok, "", csv ? "text/csv; charset=utf-8" : "application/json");
      a.response.chunked(true);
      if (csv)
        a.response.set(http::field::content_disposition, "attachment; filename=\"run-" + std::to_string(id) + ".csv\"");
      a.stream = csv ? csv_trace_source(store_, id, run->columns)
                     : json_trace_source(store_, id, run->columns, run->summary.sample_time_s);
      return a;
    }
    if (pat == "/api/runs/{id}/replay") {
      if (!req.body().empty()) object_with(parse_body(req), {}, "body");
      ReplaySlot slot(replays_running_, options_.max_concurrent_replays);
      const size_t cols = run->columns.size();
      const TraceExtent extent = store_.trace_extent(id);
      const std::int64_t rows = extent.rows;
      auto replayed = replay_run(run->document, run->changes, static_cast<long>(rows));
      const auto& tr = replayed->loop().trace();
      json result = {{"run_id", id}, {"samples_stored", rows}, {"samples_replayed", tr.rows()}};
      bool same_columns = tr.columns() == cols;
      for (size_t c = 0; same_columns && c < cols; ++c) same_columns = tr.column_names()[c] == run->columns[c];
      if (!same_columns || static_cast<std::int64_t>(tr.rows()) != rows) {
        result["matches"] = false;
        result["reason"] = same_columns ? "the replay has another number of samples" : "the replay records other columns";
        return json_response(req, http::status::ok, result);
      }
      // Chunk by chunk against the replay: one stored chunk in memory at a time.
      bool matches = true;
      for (std::int64_t k = 0; k < extent.chunks && matches; ++k) {
        auto chunk = store_.trace_chunk(id, k);
        if (!chunk) break;
        const auto replayed_rows = trace_chunk(tr, static_cast<long>(chunk->first_sample), static_cast<long>(chunk->sample_count));
        if (replayed_rows.data == chunk->data) continue;
        matches = false;
        for (size_t i = 0; i + 8 <= chunk->data.size() && i + 8 <= replayed_rows.data.size(); i += 8)
          if (std::memcmp(&chunk->data[i], &replayed_rows.data[i], 8) != 0) {
            const size_t cell = i / 8;
            result["first_difference"] = {{"sample", static_cast<std::size_t>(chunk->first_sample) + cell / cols},
                                          {"column", run->columns[cell % cols]}};
            break;
          }
      }
      result["matches"] = matches;
      return json_response(req, http::status::ok, result);
    }
  }
  if (auto res = dispatch_courses(call)) return std::move(*res);
  if (auto res = dispatch_rigs(call)) return std::move(*res);
  throw HttpError{http::status::not_found, "no API route " + path};
}

}  // namespace maglev::server
