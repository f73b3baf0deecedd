// Request handling of the lab server: routing, authentication, and every endpoint.
#include "maglev/server/api.h"

#include "api_util.h"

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
      {v::post, "/api/logout", "sign out: revokes the session cookie"},
      {v::get, "/api/me", "the signed-in user"},
      {v::post, "/api/tokens", "create a Bearer token for scripts"},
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

App::App(Store& store, SessionManager& sessions, const ServerOptions& options, ServerMetrics& metrics)
    : store_(store), sessions_(sessions), options_(options), metrics_(metrics),
      login_limiter_(options.login_attempts_per_minute) {
  init_crypto();
}

std::optional<User> App::authenticate(const Request& req) {
  std::string token;
  if (auto it = req.find(http::field::authorization); it != req.end()) {
    std::string_view v = it->value();
    if (v.substr(0, 7) == "Bearer ") token = std::string(v.substr(7));
  }
  if (token.empty())
    if (auto it = req.find(http::field::cookie); it != req.end()) token = std::string(cookie_value(it->value(), kCookie));
  if (token.empty() || token.size() > 128) return std::nullopt;
  auto t = store_.find_token(token_hash(token), unix_ms());
  if (!t) return std::nullopt;
  return store_.find_user(t->user_id);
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
  const auto t0 = std::chrono::steady_clock::now();
  Call call{req, ctx, {}, {}, std::nullopt, nullptr};
  Response res;
  std::string route_name = "static";
  try {
    res = dispatch(call);
  } catch (const HttpError& e) {
    res = error_response(req, e);
  } catch (const config::ConfigError& e) {
    json issues = e.to_json()["issues"];
    res = error_response(req, {http::status::bad_request, e.what(), issues});
  } catch (const SessionError& e) {
    res = error_response(req, {static_cast<http::status>(e.status()), e.what()});
  } catch (const StoreError& e) {
    std::fprintf(stderr, "maglev-lab: storage error on %s: %s\n", std::string(req.target()).c_str(), e.what());
    res = error_response(req, {http::status::service_unavailable, "storage error; the request was not carried out"});
  } catch (const std::exception& e) {
    std::fprintf(stderr, "maglev-lab: internal error on %s: %s\n", std::string(req.target()).c_str(), e.what());
    res = error_response(req, {http::status::internal_server_error, "internal error; the request was not carried out"});
  }
  if (call.route) route_name = call.route->pattern;
  metrics_.observe_request(std::string(req.method_string()), route_name, static_cast<int>(res.result_int()),
                           std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return res;
}

std::shared_ptr<LabSession> App::authorize_stream(const Request& req, Response* refusal) {
  const std::string target(req.target());
  const auto path = target.substr(0, target.find('?'));
  std::map<std::string, std::string> params;
  if (!match("/api/sessions/{id}/stream", split_path(path), params)) {
    *refusal = error_response(req, {http::status::not_found, "no WebSocket endpoint at " + path});
    return nullptr;
  }
  // Origin: browsers always send it; it must be the server's own or an allowed one.
  if (auto it = req.find(http::field::origin); it != req.end()) {
    const std::string origin(it->value());
    bool ok = false;
    if (options_.allowed_origins.empty()) {
      std::string host(req[http::field::host]);
      ok = origin == "http://" + host || origin == "https://" + host;
    } else {
      std::stringstream ss(options_.allowed_origins);
      for (std::string o; std::getline(ss, o, ',');) ok = ok || o == origin;
    }
    if (!ok) {
      *refusal = error_response(req, {http::status::forbidden, "Origin " + origin + " is not allowed to open a stream"});
      return nullptr;
    }
  }
  std::optional<User> user;
  try {
    user = authenticate(req);
  } catch (const std::exception&) {
    user.reset();
  }
  if (!user) {
    *refusal = error_response(req, {http::status::unauthorized, "sign in first: no valid session cookie or Bearer token"});
    return nullptr;
  }
  auto s = sessions_.find(params["id"]);
  if (!s || (s->owner_id() != user->id && !can_read_all(*user))) {
    *refusal = error_response(req, {http::status::not_found, "session not found"});
    return nullptr;
  }
  return s;
}

Response App::dispatch(Call& call) {
  const Request& req = call.req;
  const std::string target(req.target());
  const auto qpos = target.find('?');
  const auto raw_path = target.substr(0, qpos);
  if (qpos != std::string::npos) call.query = parse_query(std::string_view(target).substr(qpos + 1));
  auto decoded = url_decode(raw_path, false);
  if (!decoded || decoded->find('\0') != std::string::npos)
    throw HttpError{http::status::bad_request, "request path: malformed percent escape"};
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
      if (path_known) throw HttpError{http::status::method_not_allowed, std::string(req.method_string()) + " is not allowed on " + path};
      throw HttpError{http::status::not_found, "no API route " + path};
    }
    call.user = authenticate(req);
  }

  using v = http::verb;
  const std::string pat = call.route ? call.route->pattern : "";
  const auto m = req.method();

  if (!call.route) {  // static files of the front end
    if (m != v::get && m != v::head) throw HttpError{http::status::method_not_allowed, "static files: only GET"};
    for (const auto& s : segs)
      if (s == ".." || s == "." || s.find('\\') != std::string::npos)
        throw HttpError{http::status::bad_request, "request path: '" + s + "' segments are not allowed"};
    fs::path root = options_.web_root;
    fs::path file = root;
    for (const auto& s : segs) file /= s;
    std::error_code ec;
    if (segs.empty() || fs::is_directory(file, ec)) file /= "index.html";
    const auto canon_root = fs::weakly_canonical(root, ec);
    const auto canon = fs::weakly_canonical(file, ec);
    const auto rel = canon.lexically_relative(canon_root);
    if (ec || rel.empty() || *rel.begin() == "..")
      throw HttpError{http::status::not_found, "not found: " + path};
    std::ifstream in(canon, std::ios::binary);
    if (!in) {
      if (segs.empty())
        return make_response(req, http::status::ok,
                             "<!doctype html><title>maglev-lab</title><h1>maglev-lab</h1><p>The front end is not "
                             "built (web/dist is missing). The API is at <a href=\"/api/openapi.json\">/api/openapi.json</a>.</p>",
                             "text/html; charset=utf-8");
      throw HttpError{http::status::not_found, "not found: " + path};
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

  if (pat == "/api/login" || (pat == "/api/tokens" && !call.user)) {
    const json body = object_with(parse_body(req), {"username", "password"}, "body");
    const std::string name = string_field(body, "username", "body");
    const std::string pw = string_field(body, "password", "body");
    const auto now = std::chrono::steady_clock::now();
    // failed attempts: login_attempts_per_minute per user name, ten times that per address
    if (login_limiter_.blocked("user:" + name, now) || login_limiter_.blocked("addr:" + call.ctx.client, now, 10))
      throw HttpError{http::status::too_many_requests, "too many failed sign-in attempts; wait a minute"};
    auto user = store_.find_user(name);
    if (!user || !verify_password(user->password_hash, pw)) {
      login_limiter_.failed("user:" + name, now);
      login_limiter_.failed("addr:" + call.ctx.client, now);
      throw HttpError{http::status::unauthorized, "user name or password is wrong"};
    }
    const std::string token = new_token();
    const std::int64_t expires = unix_ms() + static_cast<std::int64_t>(options_.token_lifetime_s * 1000);
    const bool cookie = pat == "/api/login";
    store_.create_token(token_hash(token), {user->id, cookie ? "session" : "api", expires});
    store_.purge_expired_tokens(unix_ms());   // expired tokens are never found; this keeps the table small
    if (cookie) {
      auto res = json_response(req, http::status::ok, {{"user", user_json(*user)}, {"expires_at_ms", expires}});
      res.set(http::field::set_cookie, std::string(kCookie) + "=" + token + "; Path=/; HttpOnly; SameSite=Strict; Max-Age=" +
                                           std::to_string(static_cast<long>(options_.token_lifetime_s)));
      return res;
    }
    return json_response(req, http::status::created, {{"token", token}, {"expires_at_ms", expires}, {"user", user_json(*user)}});
  }
  if (pat == "/api/tokens") {
    const User& u = call.need_user();
    if (!req.body().empty()) object_with(parse_body(req), {}, "body");
    const std::string token = new_token();
    const std::int64_t expires = unix_ms() + static_cast<std::int64_t>(options_.token_lifetime_s * 1000);
    store_.create_token(token_hash(token), {u.id, "api", expires});
    return json_response(req, http::status::created, {{"token", token}, {"expires_at_ms", expires}, {"user", user_json(u)}});
  }
  if (pat == "/api/logout") {
    std::string token;
    if (auto it = req.find(http::field::cookie); it != req.end()) token = std::string(cookie_value(it->value(), kCookie));
    if (auto it = req.find(http::field::authorization); it != req.end() && it->value().substr(0, 7) == "Bearer ")
      token = std::string(it->value().substr(7));
    if (!token.empty()) store_.delete_token(token_hash(token));
    auto res = json_response(req, http::status::ok, {{"signed_out", true}});
    res.set(http::field::set_cookie, std::string(kCookie) + "=; Path=/; HttpOnly; SameSite=Strict; Max-Age=0");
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
    if (!role) throw HttpError{http::status::bad_request, "body.role = '" + role_text + "': must be student, instructor or admin"};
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
      if (!rigs_) throw HttpError{http::status::not_found, "body.rig = '" + rig + "': this server has no physical rig"};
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
    if (pat == "/api/sessions/{id}/start") sessions_.start(*s);
    else if (pat == "/api/sessions/{id}/pause") sessions_.pause(*s);
    else if (pat == "/api/sessions/{id}/resume") sessions_.resume(*s);
    else if (pat == "/api/sessions/{id}/stop") sessions_.stop(*s);
    return json_response(req, http::status::ok, s->status());
  }

  // ---- runs
  if (pat == "/api/runs") {
    const User& u = call.need_user();
    RunQuery q;
    for (const auto& [k, val] : call.query) {
      auto int_param = [&](std::int64_t lo, std::int64_t hi) {
        std::int64_t x = 0;
        size_t used = 0;
        try {
          x = std::stoll(val, &used);
        } catch (...) {
          used = 0;
        }
        if (used != val.size() || val.empty() || x < lo || x > hi)
          throw HttpError{http::status::bad_request, "query " + k + " = '" + val + "': must be an integer in [" +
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
        if (val != "asc" && val != "desc") throw HttpError{http::status::bad_request, "query order = '" + val + "': must be asc or desc"};
        q.descending = val == "desc";
      } else if (k == "limit") q.limit = int_param(1, 1000);
      else if (k == "offset") q.offset = int_param(0, std::int64_t{1} << 40);
      else if (k == "started_after_ms") q.started_after_ms = int_param(0, std::int64_t{1} << 50);
      else if (k == "started_before_ms") q.started_before_ms = int_param(0, std::int64_t{1} << 50);
      else
        throw HttpError{http::status::bad_request, "query " + k + ": unknown parameter (accepted: preset, controller_type, "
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
    const size_t cols = run->columns.size();
    std::int64_t rows = 0;
    auto data = stored_rows(store_, id, &rows);
    auto value = [&](std::int64_t r, size_t c) {
      double x;
      std::memcpy(&x, data.data() + (static_cast<size_t>(r) * cols + c) * 8, 8);
      return x;
    };
    if (pat == "/api/runs/{id}/trace.csv") {
      std::string out;
      for (size_t c = 0; c < cols; ++c) out += (c ? "," : "") + run->columns[c];
      out += "\n";
      char buf[32];
      for (std::int64_t r = 0; r < rows; ++r) {
        for (size_t c = 0; c < cols; ++c) {
          std::snprintf(buf, sizeof buf, "%.17g", value(r, c));
          if (c) out += ',';
          out += buf;
        }
        out += '\n';
      }
      auto res = make_response(req, http::status::ok, std::move(out), "text/csv; charset=utf-8");
      res.set(http::field::content_disposition, "attachment; filename=\"run-" + std::to_string(id) + ".csv\"");
      return res;
    }
    if (pat == "/api/runs/{id}/trace.json") {
      json columns = json::object();
      for (size_t c = 0; c < cols; ++c) {
        json col = json::array();
        for (std::int64_t r = 0; r < rows; ++r) {
          const double x = value(r, c);
          col.push_back(std::isfinite(x) ? json(x) : json(nullptr));
        }
        columns[run->columns[c]] = std::move(col);
      }
      return json_response(req, http::status::ok, {{"run_id", id}, {"sample_time_s", run->summary.sample_time_s},
                                                   {"rows", rows}, {"columns", run->columns}, {"data", columns}});
    }
    if (pat == "/api/runs/{id}/replay") {
      if (!req.body().empty()) object_with(parse_body(req), {}, "body");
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
      const auto mine_rows = trace_chunk(tr, 0, static_cast<long>(rows));
      result["matches"] = mine_rows.data == data;
      if (mine_rows.data != data) {
        for (size_t i = 0; i < data.size(); i += 8)
          if (std::memcmp(&data[i], &mine_rows.data[i], 8) != 0) {
            const size_t cell = i / 8;
            result["first_difference"] = {{"sample", cell / cols}, {"column", run->columns[cell % cols]}};
            break;
          }
      }
      return json_response(req, http::status::ok, result);
    }
  }
  if (auto res = dispatch_courses(call)) return std::move(*res);
  if (auto res = dispatch_rigs(call)) return std::move(*res);
  throw HttpError{http::status::not_found, "no API route " + path};
}

}  // namespace maglev::server
