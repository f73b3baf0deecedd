// The lab as an LTI 1.3 tool (lti.h, docs/lti.md): the tool's key set, the OIDC login and the
// launch, which a platform's pages reach across sites (so these routes are exempt from the
// JSON-only and same-origin checks: Route::cross_site), and the administrator's registration of
// platforms. A refused login or launch is an HTML page that says why, and signs nobody in.
#include "course_common.h"
#include "lab.h"

#include "maglev/server/lti.h"
#include "maglev/server/lti_store.h"
#include "maglev/server/score_outbox.h"

#include <sodium.h>

#include <chrono>

namespace maglev::server {
namespace {

LtiTool& tool(Lab& lab) {
  if (!lab.lti) throw HttpError{http::status::not_found, "this server has no LTI tool"};
  return *lab.lti;
}

std::string html_escape(std::string_view s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '&': out += "&amp;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

Response page(const Call& call, http::status status, const std::string& title, const std::string& text) {
  const std::string body = "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>" + html_escape(title) +
                           "</title></head><body><h1>" + html_escape(title) + "</h1><p>" + html_escape(text) +
                           "</p></body></html>\n";
  return make_response(call.req, status, body, "text/html; charset=utf-8");
}

Response refused(const Call& call, const std::string& why) {
  return page(call, http::status::bad_request, "The lab could not start from your LMS",
              config::excerpt(why, 600));
}

// The tool's origin as platforms and browsers reach it: public_url, else the request's Host.
std::string tool_base(const Lab& lab, const Call& call) {
  if (!lab.options.public_url.empty()) {
    std::string b = lab.options.public_url;
    while (!b.empty() && b.back() == '/') b.pop_back();
    return b;
  }
  const auto host = call.req.find(http::field::host);
  if (host == call.req.end()) throw HttpError{http::status::bad_request, "the request has no Host header"};
  return std::string(call.client.secure ? "https://" : "http://") + std::string(host->value());
}

// The fields of a GET's query or of a POST's form body.
std::map<std::string, std::string> fields(const Call& call) {
  if (call.req.method() == http::verb::get) return call.query;
  const auto type = call.req.find(http::field::content_type);
  if (type == call.req.end() || type->value().find("application/x-www-form-urlencoded") != 0)
    throw HttpError{http::status::unsupported_media_type, "an LTI message is a form post (application/x-www-form-urlencoded)"};
  return parse_query(call.req.body());
}

Answer jwks(Lab& lab, Call& call) {
  auto res = reply(call, tool(lab).keys().jwks(unix_ms()));
  res.set(http::field::cache_control, "max-age=300");
  return res;
}

Answer login(Lab& lab, Call& call) {
  auto& t = tool(lab);
  try {
    const auto r = t.login(fields(call), tool_base(lab, call), unix_ms());
    Response res = make_response(call.req, http::status::found, "", "text/plain");
    res.set(http::field::location, r.location);
    // The launch comes back as a cross-site form post: only a SameSite=None cookie comes with it,
    // and browsers keep those only when Secure.
    // Partitioned (CHIPS): inside the LMS's iframe it is kept for that LMS's pages even where
    // third-party cookies are blocked; in a window of its own it is an ordinary cookie.
    res.set(http::field::set_cookie, r.cookie_name + "=" + r.cookie_value + "; Path=/lti/; HttpOnly; Secure; SameSite=None; Partitioned; Max-Age=" +
                                         std::to_string(LtiTool::kStateLifetimeMs / 1000));
    return res;
  } catch (const LtiError& e) {
    return refused(call, e.what());
  }
}

Answer launch(Lab& lab, Call& call) {
  auto& t = tool(lab);
  const std::int64_t now = unix_ms();
  LtiSignIn who;
  std::string state, location = "/";
  try {
    const auto f = fields(call);
    auto get = [&](const char* k) {
      auto it = f.find(k);
      return it == f.end() ? std::string() : it->second;
    };
    if (f.count("error"))
      return refused(call, "the LMS refused the launch: " + get("error") + " " + get("error_description"));
    state = get("state");
    const auto cookies = call.req.find(http::field::cookie);
    const std::string cookie_header = cookies == call.req.end() ? std::string() : std::string(cookies->value());
    const LtiLaunch l = t.launch(get("id_token"), state,
                                 [&](const std::string& name) { return std::string(cookie_value(cookie_header, name)); }, now);
    const bool deep_link = l.message_type == "LtiDeepLinkingRequest";
    if (deep_link && l.role() != LaunchRole::instructor)   // before anything is provisioned
      throw LtiError("only an instructor of the course adds lab activities to it (this launch's roles give no instructor role)");
    who = t.provision(l, now);
    // Where the browser goes: the deep linking picker, the assignment of a resource link made by
    // one, or the course.
    if (deep_link) location = "/#/deep-link/" + t.begin_deep_link(l, who, now);
    else if (const auto a = who.course_id ? t.launch_assignment(l, who.course_id) : std::nullopt)
      location = "/#/assignments/" + std::to_string(*a);
    else if (who.course_id)
      location = "/#/courses/" + std::to_string(who.course_id);
  } catch (const LtiError& e) {
    return refused(call, e.what());
  }
  const auto user = lab.store.find_user(who.user_id);
  if (!user) throw HttpError{http::status::internal_server_error, "the launched user vanished"};
  Response res = make_response(call.req, http::status::see_other, "", "text/plain");
  res.set(http::field::location, location);
  // In the LMS's iframe (the browser says so: Sec-Fetch-Dest) the session cookie must be one the
  // browser keeps for a framed page (auth_routes.cpp); in a window of its own, the usual one.
  const auto dest = call.req.find("Sec-Fetch-Dest");
  const auto site = call.req.find("Sec-Fetch-Site");
  const bool framed = dest != call.req.end() && (dest->value() == "iframe" || dest->value() == "frame") &&
                      site != call.req.end() && site->value() == "cross-site";
  res.insert(http::field::set_cookie, browser_session_cookie(lab, *user, call.client.secure, framed, now));
  res.insert(http::field::set_cookie, LtiTool::state_cookie_name(state) + "=; Path=/lti/; HttpOnly; Secure; SameSite=None; Partitioned; Max-Age=0");
  return res;
}

// ---------------------------------------------------------------- deep linking

// The deep linking request of `token` for the signed-in user who launched it, or 404.
LtiDeepLink deep_link_of(Lab& lab, const Call& call, const std::string& token, std::int64_t now) {
  const User& u = call.need_user();
  auto d = token.size() <= 200 ? lab.store.lti().find_deep_link(token_hash(token), now) : std::nullopt;
  if (!d || d->user_id != u.id)
    throw HttpError{http::status::not_found, "no such deep linking request: it was answered already, or it expired after " +
                                                 std::to_string(LtiTool::kDeepLinkLifetimeMs / 60000) +
                                                 " minutes (add the activity from the LMS again)"};
  return *d;
}

// GET /api/lti/deep-links/{token}: what the picker shows (the course and its assignments).
Answer get_deep_link(Lab& lab, Call& call) {
  const auto now = unix_ms();
  const LtiDeepLink d = deep_link_of(lab, call, call.params.at("token"), now);
  const auto course = lab.store.courses().get_course(d.course_id);
  if (!course) throw HttpError{http::status::not_found, "the course of this request was deleted"};
  const auto platform = lab.store.lti().get_platform(d.platform_id);
  json as = json::array();
  for (const auto& a : lab.store.courses().list_assignments(d.course_id)) as.push_back(assignment_json(a, true));
  const json& s = d.settings;
  return reply(call, {{"course", course_view(lab, call.need_user(), *course)},
                      {"assignments", as},
                      {"platform", platform ? platform->name : std::string()},
                      {"return_origin", url_origin(s.value("deep_link_return_url", ""))},
                      {"title", s.contains("title") && s["title"].is_string() ? s["title"] : json(nullptr)},
                      {"accept_lineitem", !s.contains("accept_lineitem") || s["accept_lineitem"] != false},
                      {"expires_at_ms", d.expires_at_ms}});
}

// The page that posts the signed answer to the LMS: by script at once, or by its button. Its
// policy lets it post to the LMS's return URL only and run only its own line of script.
Response post_back_page(const Call& call, const LtiTool::DeepLinkAnswer& answer) {
  static const std::string script = "document.getElementById('back').submit();";
  unsigned char digest[crypto_hash_sha256_BYTES];
  crypto_hash_sha256(digest, reinterpret_cast<const unsigned char*>(script.data()), script.size());
  char b64[sodium_base64_ENCODED_LEN(crypto_hash_sha256_BYTES, sodium_base64_VARIANT_ORIGINAL)];
  sodium_bin2base64(b64, sizeof b64, digest, sizeof digest, sodium_base64_VARIANT_ORIGINAL);
  const std::string origin = url_origin(answer.return_url);
  if (origin.empty()) throw HttpError{http::status::bad_gateway, "the LMS's return URL is not one a page can post to"};
  const std::string body =
      "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>Back to your LMS</title></head><body>"
      "<h1>Back to your LMS</h1><p>" + html_escape(answer.message) + "</p>"
      "<form id=\"back\" method=\"post\" action=\"" + html_escape(answer.return_url) + "\">"
      "<input type=\"hidden\" name=\"JWT\" value=\"" + html_escape(answer.jwt) + "\">"
      "<button type=\"submit\">Return to the LMS</button></form>"
      "<script>" + script + "</script></body></html>\n";
  Response res = make_response(call.req, http::status::ok, body, "text/html; charset=utf-8");
  res.set("Content-Security-Policy", "default-src 'none'; script-src 'sha256-" + std::string(b64) +
                                         "'; form-action " + origin + "; base-uri 'none'; frame-ancestors " + origin);
  res.set(http::field::cache_control, "no-store");
  return res;
}

// POST /lti/deep-links/{token} (the picker's form: assignment_id, or cancel): the answer to the
// LMS, once. The request is taken before it is answered, so a second post finds nothing.
Answer answer_deep_link(Lab& lab, Call& call) {
  auto& t = tool(lab);
  const auto now = unix_ms();
  const std::string token = call.params.at("token");
  std::optional<LtiDeepLink> found;
  try {
    found = deep_link_of(lab, call, token, now);
  } catch (const HttpError& e) {   // the browser navigated here: a page, not JSON
    return page(call, e.status, "No such request of your LMS", e.message);
  }
  const LtiDeepLink& d = *found;
  const auto course = lab.store.courses().get_course(d.course_id);
  if (!course || staff_role(lab.store.courses(), call.need_user(), *course) != CourseRole::instructor)
    return page(call, http::status::forbidden, "Only an instructor of the course adds lab activities",
                "You are no longer an instructor of this course.");
  const auto f = fields(call);
  std::optional<AssignmentRecord> a;
  if (!f.count("cancel")) {
    const auto it = f.find("assignment_id");
    if (it == f.end() || it->second.empty())
      return page(call, http::status::bad_request, "Choose a lab assignment", "The form had no assignment_id: go back and pick one.");
    a = lab.store.courses().get_assignment(parse_id(it->second, "assignment"));
    if (!a || a->course_id != d.course_id)
      return page(call, http::status::not_found, "No such assignment in this course",
                  "The assignment " + config::excerpt(it->second, 20) + " is not one of this course's: go back and pick one of the list.");
  }
  // Signed and built first (nothing is changed by that), then the request is taken: what fails
  // leaves it waiting for another try; of two posts at once, one answers.
  Response res;
  try {
    res = post_back_page(call, t.answer_deep_link(d, a ? &*a : nullptr, tool_base(lab, call), now));
  } catch (const LtiError& e) {
    return page(call, http::status::bad_gateway, "The lab could not answer your LMS", e.what());
  }
  if (!lab.store.lti().take_deep_link(token_hash(token)))
    return page(call, http::status::not_found, "This request was answered already",
                "The LMS has had the lab's answer to this request; add the activity from the LMS again for another.");
  return res;
}

// ---------------------------------------------------------------- registration (admin)

json platform_json(const LtiPlatform& p) {
  return {{"id", p.id},
          {"name", p.name},
          {"issuer", p.issuer},
          {"client_id", p.client_id},
          {"auth_endpoint", p.auth_endpoint},
          {"token_endpoint", p.token_endpoint},
          {"jwks_url", p.jwks_url},
          {"deployment_ids", p.deployment_ids},
          {"created_at_ms", p.created_at_ms}};
}

Answer list_platforms(Lab& lab, Call& call) {
  call.need_role(Role::admin);
  json out = json::array();
  for (const auto& p : lab.store.lti().list_platforms()) out.push_back(platform_json(p));
  return reply(call, {{"platforms", out}});
}

Answer create_platform(Lab& lab, Call& call) {
  call.need_role(Role::admin);
  const json body = object_with(parse_body(call.req),
                                {"name", "issuer", "client_id", "auth_endpoint", "token_endpoint", "jwks_url", "deployment_ids"},
                                "body");
  LtiPlatform p;
  p.name = string_field(body, "name", "body");
  p.issuer = string_field(body, "issuer", "body");
  p.client_id = string_field(body, "client_id", "body");
  p.auth_endpoint = string_field(body, "auth_endpoint", "body");
  p.token_endpoint = string_field(body, "token_endpoint", "body");
  p.jwks_url = string_field(body, "jwks_url", "body");
  if (!body.contains("deployment_ids") || !body["deployment_ids"].is_array())
    throw HttpError{http::status::bad_request, "body.deployment_ids: a list of the deployment ids the LMS shows"};
  for (const auto& d : body["deployment_ids"]) {
    if (!d.is_string()) throw HttpError{http::status::bad_request, "body.deployment_ids: each must be a string"};
    p.deployment_ids.push_back(d);
  }
  p.created_at_ms = unix_ms();
  try {
    tool(lab).check_platform(p);
  } catch (const LtiError& e) {
    throw HttpError{http::status::bad_request, std::string("body.") + e.what()};
  }
  try {
    p.id = lab.store.lti().create_platform(p);
  } catch (const StoreError& e) {
    if (std::string(e.what()).find("already registered") != std::string::npos)
      throw HttpError{http::status::conflict, "this issuer and client id are registered already"};
    throw;
  }
  tool(lab).forget_platform(p.id);
  if (lab.platforms_changed) lab.platforms_changed();
  return reply(call, platform_json(*lab.store.lti().get_platform(p.id)), http::status::created);
}

Answer delete_platform(Lab& lab, Call& call) {
  call.need_role(Role::admin);
  const auto id = parse_id(call.params.at("id"), "platform");
  if (!lab.store.lti().delete_platform(id)) throw HttpError{http::status::not_found, "no such platform"};
  tool(lab).forget_platform(id);
  if (lab.platforms_changed) lab.platforms_changed();
  return reply(call, {{"deleted", id}});
}

Answer rotate_key(Lab& lab, Call& call) {
  call.need_role(Role::admin);
  no_body(call);
  const auto now = unix_ms();
  const std::string kid = tool(lab).keys().rotate(now);
  return reply(call, {{"kid", kid},
                      {"signs_from_ms", now + static_cast<std::int64_t>(lab.options.lti_key_lead_s * 1000)},
                      {"jwks", tool(lab).keys().jwks(now)}},
               http::status::created);
}

// POST /api/courses/{id}/roster/sync: the course's roster from its LMS (NRPS), for its instructors.
Answer sync_roster(Lab& lab, Call& call) {
  const User& u = call.need_user();
  no_body(call);
  const Course c = teacher_course(lab.store.courses(), u, parse_id(call.params.at("id"), "course"));
  try {
    const auto r = tool(lab).sync_roster(c.id, unix_ms());
    return reply(call, {{"pages", r.pages},
                        {"members", r.members},
                        {"enrolled", r.enrolled},
                        {"already_enrolled", r.already},
                        {"staff", r.staff},
                        {"dropped", r.dropped},
                        {"dropped_users", r.dropped_users},
                        {"course", course_json(*lab.store.courses().get_course(c.id), true)}});
  } catch (const LtiError& e) {
    throw HttpError{http::status::bad_gateway, e.what()};
  }
}

// GET /api/assignments/{id}/scores: the delivery of each score to the LMS (the course's staff).
Answer list_scores(Lab& lab, Call& call) {
  const User& u = call.need_user();
  auto& courses = lab.store.courses();
  const auto [a, c] = teacher_assignment(courses, u, call.params.at("id"), CourseRole::assistant);
  std::map<std::int64_t, std::string> names;
  for (const auto& s : courses.course_students(c.id)) names[s.id] = s.username;
  json out = json::array();
  for (const auto& o : lab.store.lti().scores_of(a.id)) {
    json j = {{"id", o.id},
              {"student_id", o.student_id},
              {"student", names.count(o.student_id) ? names[o.student_id] : ""},
              {"score", o.score},
              {"state", o.state},
              {"attempts", o.attempts},
              {"created_at_ms", o.created_at_ms},
              {"sent_at_ms", o.sent_at_ms ? json(*o.sent_at_ms) : json(nullptr)},
              {"next_attempt_at_ms", o.state == "pending" ? json(o.next_attempt_at_ms) : json(nullptr)},
              {"last_error", o.last_error.empty() ? json(nullptr) : json(o.last_error)}};
    out.push_back(std::move(j));
  }
  return reply(call, {{"scores", out}});
}

// POST /api/assignments/{id}/scores/resend: every enrolled student's current score again.
Answer resend_scores(Lab& lab, Call& call) {
  const User& u = call.need_user();
  no_body(call);
  auto& courses = lab.store.courses();
  const auto [a, c] = teacher_assignment(courses, u, call.params.at("id"), CourseRole::assistant);
  if (!lab.scores) throw HttpError{http::status::service_unavailable, "this server sends no scores to an LMS"};
  int queued = 0;
  const auto now = unix_ms();
  for (const auto& s : courses.course_students(c.id))
    if (lab.scores->enqueue(a.id, s.id, now)) ++queued;
  return reply(call, {{"queued", queued}}, http::status::accepted);
}

// What an administrator pastes into the LMS (docs/lti.md).
Answer tool_configuration(Lab& lab, Call& call) {
  call.need_role(Role::admin);
  const std::string base = tool_base(lab, call);
  return reply(call, {{"tool_url", base + "/"},
                      {"initiate_login_url", base + "/lti/login"},
                      {"redirect_uris", {base + "/lti/launch"}},
                      {"public_jwks_url", base + "/lti/jwks"},
                      {"deep_linking_url", base + "/lti/launch"}});
}

}  // namespace

std::vector<Route> lti_routes() {
  using v = http::verb;
  return {
      {v::get, "/lti/jwks", "the tool's public keys (JWKS)", jwks},
      {v::get, "/lti/login", "LTI 1.3 OIDC third-party initiated login", login, true},
      {v::post, "/lti/login", "LTI 1.3 OIDC third-party initiated login (form post)", login, true},
      {v::post, "/lti/launch", "LTI 1.3 launch: the platform's id_token (form post)", launch, true},
      {v::get, "/api/lti/deep-links/{token}", "a deep linking request waiting for the instructor's choice (its launcher)", get_deep_link},
      {v::post, "/lti/deep-links/{token}", "answer a deep linking request: the chosen assignment, posted back to the LMS (the picker's form)",
       answer_deep_link, false, true},
      {v::get, "/api/admin/lti/platforms", "registered LTI platforms (admin)", list_platforms},
      {v::post, "/api/admin/lti/platforms", "register an LTI platform (admin)", create_platform},
      {v::delete_, "/api/admin/lti/platforms/{id}", "remove an LTI platform (admin)", delete_platform},
      {v::post, "/api/admin/lti/keys", "rotate the tool's signing key (admin)", rotate_key},
      {v::post, "/api/courses/{id}/roster/sync", "sync the course's roster from its LMS (LTI NRPS; instructors)", sync_roster},
      {v::get, "/api/assignments/{id}/scores", "each score's delivery to the LMS (LTI AGS; the course's staff)", list_scores},
      {v::post, "/api/assignments/{id}/scores/resend", "send every student's current score to the LMS again (the course's staff)", resend_scores},
      {v::get, "/api/admin/lti/configuration", "the tool's URLs to paste into an LMS (admin)", tool_configuration},
  };
}

}  // namespace maglev::server
