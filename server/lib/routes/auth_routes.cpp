// Sign-in, sign-out and tokens (docs/security.md): the browser's HttpOnly session cookie, the
// device cookie that keeps a known browser out of its address's throttle, and Bearer tokens for
// scripts.
#include "lab.h"

#include "maglev/server/lti_store.h"

#include <chrono>
#include <cmath>

namespace maglev::server {
namespace {

std::string cookie_header(const std::string& token, long max_age_s, bool secure) {
  return std::string(kCookie) + "=" + token + "; Path=/; HttpOnly; SameSite=Strict; Max-Age=" + std::to_string(max_age_s) +
         (secure ? "; Secure" : "");
}

// The session cookie of a page inside an LMS's iframe (docs/lti.md): the browser keeps a
// SameSite=Strict cookie only for a page of the same site as the top window, so this one is
// SameSite=None, and Partitioned (CHIPS): kept apart for the LMS that frames the lab, so that it
// goes with the lab's requests only under that LMS's pages, even where third-party cookies are
// blocked. Its CSRF defence stays the JSON-only and same-origin checks of every state change.
std::string framed_cookie_header(const std::string& token, long max_age_s) {
  return std::string(kCookie) + "=" + token + "; Path=/; HttpOnly; Secure; SameSite=None; Partitioned; Max-Age=" +
         std::to_string(max_age_s);
}

// Signing out ends both kinds of session cookie.
void clear_session_cookies(Response& res, bool secure) {
  res.set(http::field::set_cookie, cookie_header("", 0, secure));
  res.insert(http::field::set_cookie, framed_cookie_header("", 0));
}

// The device cookie (auth.h): sent back only to the sign-in route, kept a year.
constexpr const char* kDeviceCookie = "maglev_device";
std::string device_cookie_header(const std::string& value, bool secure) {
  return std::string(kDeviceCookie) + "=" + value + "; Path=/api/login; HttpOnly; SameSite=Strict; Max-Age=" +
         std::to_string(365L * 86400) + (secure ? "; Secure" : "");
}

int retry_after(double wait_s) { return std::max(1, static_cast<int>(std::ceil(wait_s))); }

HttpError too_many_tokens(const Lab& lab) {
  return HttpError{http::status::too_many_requests,
                   "you hold " + std::to_string(lab.options.max_api_tokens_per_user) +
                       " API tokens already (max_api_tokens_per_user); revoke one first (GET /api/tokens, DELETE "
                       "/api/tokens/{id})"};
}

// The throttle keys of one sign-in attempt. Failures slow down further tries per (user name,
// address) and per address, never per user name alone: an attacker elsewhere cannot lock the
// user out. A browser that signed in as this user before (a valid device cookie) is throttled
// on its own failures only: guesses from the same address cannot hold it back either.
struct ThrottleKeys {
  bool possible_name = false;
  bool known_device = false;
  std::string address;
  std::string pair;
};

ThrottleKeys throttle_keys(const Lab& lab, const Call& call, const std::string& name) {
  ThrottleKeys k;
  k.possible_name = check_username_rules(name).empty();
  std::string device_nonce;
  if (k.possible_name)
    if (auto it = call.req.find(http::field::cookie); it != call.req.end())
      device_nonce = device_cookie_nonce(lab.device_key, cookie_value(it->value(), kDeviceCookie), name);
  k.known_device = !device_nonce.empty();
  k.address = "addr\n" + call.client.key;
  k.pair = k.known_device ? "device\n" + device_nonce : "pair\n" + name + "\n" + call.client.key;
  return k;
}

// The user whose name and password the body gives, or 401 (429 while throttled).
User check_password(Lab& lab, const Call& call) {
  const json body = object_with(parse_body(call.req), {"username", "password"}, "body");
  const std::string name = string_field(body, "username", "body");
  const std::string pw = string_field(body, "password", "body");
  if (pw.size() > 1024) throw HttpError{http::status::bad_request, "body.password: at most 1024 bytes"};
  const auto now = std::chrono::steady_clock::now();
  const ThrottleKeys keys = throttle_keys(lab, call, name);
  FailureThrottle& throttle = lab.sign_in_throttle;
  const double wait = std::max(keys.known_device ? 0.0 : throttle.wait_s(keys.address, now),
                               keys.possible_name ? throttle.wait_s(keys.pair, now) : 0.0);
  if (wait > 0)
    throw HttpError{http::status::too_many_requests,
                    std::string(keys.known_device ? "too many failed sign-ins from this browser"
                                                  : "too many failed sign-ins from your address") +
                        (keys.possible_name ? " for this user" : "") + "; try again in " +
                        std::to_string(retry_after(wait)) + " s",
                    nullptr, retry_after(wait)};
  std::optional<User> user;
  bool ok = false;
  if (keys.possible_name) {
    user = lab.store.find_user(name);
    if (user) ok = verify_password(user->password_hash, pw);
    else verify_dummy_password(pw, lab.options.hash_cost());   // as slow as a real check
  }
  if (!ok) {
    const FailureThrottle::Policy pair_policy{lab.options.login_free_failures, lab.options.login_max_delay_s};
    const FailureThrottle::Policy address_policy{lab.options.login_free_failures_per_address, lab.options.login_max_delay_s};
    if (!keys.known_device) throttle.failed(keys.address, address_policy, now);
    if (keys.possible_name) throttle.failed(keys.pair, pair_policy, now);
    throw HttpError{http::status::unauthorized, "user name or password is wrong"};
  }
  throttle.succeeded(keys.pair);
  return *user;
}

// A new cookie (kind "session") or API token (kind "api") of the user: its id, the token, expiry.
struct NewToken {
  std::int64_t id;
  std::string token;
  std::int64_t expires_at_ms;
};

NewToken issue_token(Lab& lab, const User& user, const std::string& kind, std::int64_t now_ms) {
  NewToken t{0, new_token(), now_ms + static_cast<std::int64_t>(lab.options.token_lifetime_s * 1000)};
  t.id = lab.store.create_token(token_hash(t.token), {user.id, kind, t.expires_at_ms, now_ms, 0});
  return t;
}

// POST /api/login (cookie) and POST /api/tokens without a signed-in user (a script's token).
Response sign_in(Lab& lab, Call& call, bool cookie) {
  const User user = check_password(lab, call);
  const std::int64_t now_ms = unix_ms();
  lab.store.purge_expired_tokens(now_ms);   // expired tokens are never found; this keeps the table small
  if (!cookie && lab.store.count_tokens(user.id, "api", now_ms) >= lab.options.max_api_tokens_per_user)
    throw too_many_tokens(lab);
  // A new browser sign-in ends the oldest past the cap.
  if (cookie) lab.store.trim_tokens(user.id, "session", lab.options.max_sign_ins_per_user - 1, now_ms);
  const NewToken t = issue_token(lab, user, cookie ? "session" : "api", now_ms);
  if (!cookie)
    return reply(call, {{"token", t.token}, {"id", t.id}, {"expires_at_ms", t.expires_at_ms}, {"user", user_json(user)}},
                 http::status::created);
  auto res = reply(call, {{"user", user_json(user)}, {"expires_at_ms", t.expires_at_ms}, {"token_id", t.id}});
  const bool secure = call.client.secure;
  res.insert(http::field::set_cookie, cookie_header(t.token, static_cast<long>(lab.options.token_lifetime_s), secure));
  res.insert(http::field::set_cookie, device_cookie_header(make_device_cookie(lab.device_key, user.username), secure));
  return res;
}

Answer login(Lab& lab, Call& call) { return sign_in(lab, call, true); }

Answer create_token(Lab& lab, Call& call) {
  if (!call.user) return sign_in(lab, call, false);
  const User& u = *call.user;
  no_body(call);
  const std::int64_t now_ms = unix_ms();
  if (lab.store.count_tokens(u.id, "api", now_ms) >= lab.options.max_api_tokens_per_user) throw too_many_tokens(lab);
  const NewToken t = issue_token(lab, u, "api", now_ms);
  return reply(call, {{"token", t.token}, {"id", t.id}, {"expires_at_ms", t.expires_at_ms}, {"user", user_json(u)}},
               http::status::created);
}

Answer list_tokens(Lab& lab, Call& call) {
  const User& u = call.need_user();
  json out = json::array();
  for (const auto& t : lab.store.list_tokens(u.id, unix_ms()))
    out.push_back({{"id", t.id}, {"kind", t.kind}, {"created_at_ms", t.created_at_ms}, {"expires_at_ms", t.expires_at_ms},
                   {"current", t.id == call.token_id}});
  return reply(call, {{"tokens", out}});
}

Answer revoke_token(Lab& lab, Call& call) {
  const User& u = call.need_user();
  const auto id = parse_id(call.params["id"], "token");
  if (!lab.store.delete_user_token(u.id, id)) throw HttpError{http::status::not_found, "token not found"};
  auto res = reply(call, {{"revoked", id}});
  if (id == call.token_id && call.token_kind == "session") clear_session_cookies(res, call.client.secure);
  return res;
}

Answer logout(Lab& lab, Call& call) {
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
    out["revoked"] = lab.store.delete_user_tokens(u.id);
  } else if (call.token_id != 0) {
    lab.store.delete_user_token(call.user->id, call.token_id);
    out["revoked"] = 1;
  }
  auto res = reply(call, out);
  clear_session_cookies(res, call.client.secure);
  return res;
}

// The user, with the name its LMS gave it (display_name, or null) and whether it is staff of a
// course (teaches: an LTI launch makes a student account an instructor or assistant of its course).
Answer me(Lab& lab, Call& call) {
  const User& u = call.need_user();
  json j = user_json(u);
  const auto name = lab.store.lti().lti_name(u.id);
  j["display_name"] = name ? json(*name) : json(nullptr);
  j["teaches"] = u.role != Role::student || !lab.store.courses().staff_courses(u.id).empty();
  return reply(call, j);
}

}  // namespace

std::string browser_session_cookie(Lab& lab, const User& user, bool secure, bool framed, std::int64_t now_ms) {
  lab.store.purge_expired_tokens(now_ms);
  lab.store.trim_tokens(user.id, "session", lab.options.max_sign_ins_per_user - 1, now_ms);
  const NewToken t = issue_token(lab, user, "session", now_ms);
  const auto age = static_cast<long>(lab.options.token_lifetime_s);
  return framed ? framed_cookie_header(t.token, age) : cookie_header(t.token, age, secure);
}

std::vector<Route> auth_routes() {
  using v = http::verb;
  return {
      {v::post, "/api/login", "sign in: sets the HttpOnly session cookie", login},
      {v::post, "/api/logout", "sign out: revokes the session cookie (?all=1: every cookie and token of the user)", logout},
      {v::get, "/api/me", "the signed-in user", me},
      {v::post, "/api/tokens", "create a Bearer token for scripts", create_token},
      {v::get, "/api/tokens", "the caller's live cookies and tokens", list_tokens},
      {v::delete_, "/api/tokens/{id}", "revoke one of the caller's cookies or tokens", revoke_token},
  };
}

}  // namespace maglev::server
