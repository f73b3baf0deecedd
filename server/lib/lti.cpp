// The LTI 1.3 tool: keys, login, launch, provisioning (lti.h).
#include "maglev/server/lti.h"

#include "maglev/config/json_text.h"
#include "maglev/server/auth.h"
#include "maglev/server/course_store.h"
#include "routes/course_common.h"

#include <sodium.h>

#include <algorithm>
#include <set>

namespace maglev::server {

using nlohmann::json;

namespace {

constexpr std::int64_t kSkewS = 60;            // clock skew allowed on exp and iat
constexpr std::int64_t kMaxTokenAgeS = 3600;   // an id_token issued longer ago is stale
constexpr std::size_t kMaxId = 255;
constexpr std::size_t kMaxText = 200;
constexpr std::int64_t kMaxLaunchStates = 100000;
constexpr auto kMinRefetch = std::chrono::seconds(10);   // a JWKS is fetched again at most this often
constexpr auto kKeysTtl = std::chrono::hours(1);          // and at the latest after this (a revoked key goes)

const char* kMembership = "http://purl.imsglobal.org/vocab/lis/v2/membership#";

// A claim that must be a string of 1..max bytes; `what` names it in the message.
std::string required_string(const json& claims, const char* key, const std::string& what, std::size_t max = kMaxId) {
  if (!claims.contains(key)) throw LtiError("the launch has no " + what + " (claim " + key + ")");
  const auto& v = claims[key];
  if (!v.is_string() || v.get_ref<const std::string&>().empty())
    throw LtiError("the launch's " + what + " (claim " + key + ") must be a non-empty string");
  if (v.get_ref<const std::string&>().size() > max)
    throw LtiError("the launch's " + what + " (claim " + key + ") is longer than " + std::to_string(max) + " bytes");
  return v.get<std::string>();
}

std::string optional_string(const json& obj, const char* key, std::size_t max = kMaxText) {
  if (!obj.is_object() || !obj.contains(key) || !obj[key].is_string()) return "";
  return config::excerpt(obj[key].get<std::string>(), max - 3);
}

std::int64_t required_time(const json& claims, const char* key) {
  if (!claims.contains(key) || !claims[key].is_number())
    throw LtiError(std::string("the launch has no ") + key + " time (a number of seconds)");
  const double t = claims[key].get<double>();
  if (!(t > 0 && t < 1e11)) throw LtiError(std::string("the launch's ") + key + " is not a time");
  return static_cast<std::int64_t>(t);
}

std::optional<std::string> optional_url(const json& obj, const char* key) {
  if (!obj.is_object() || !obj.contains(key) || !obj[key].is_string()) return std::nullopt;
  const auto& s = obj[key].get_ref<const std::string&>();
  if (s.empty() || s.size() > 2000) return std::nullopt;
  return s;
}

std::string hex_hash(std::string_view text, std::size_t bytes) {
  unsigned char h[32];
  crypto_generichash(h, bytes, reinterpret_cast<const unsigned char*>(text.data()), text.size(), nullptr, 0);
  char hex[65];
  sodium_bin2hex(hex, sizeof hex, h, bytes);
  return hex;
}

std::string with_query(const std::string& url, const std::string& query) {
  return url + (url.find('?') == std::string::npos ? "?" : "&") + query;
}

}  // namespace

// ---------------------------------------------------------------- roles

LaunchRole launch_role(const std::vector<std::string>& roles) {
  // LIS v2 context roles (LTI 1.3 Core §A.2.2) and the short names of LTI 1.1 that some platforms
  // still send. A teaching assistant comes as the sub-role Instructor#TeachingAssistant, usually
  // with the principal role Instructor beside it (the spec's advice, Canvas's habit): the sub-role
  // decides, so a TA is never made an instructor. Institution and system roles give nothing here.
  bool instructor = false, assistant = false, learner = false;
  for (const auto& r : roles) {
    std::string name = r;
    if (name.rfind(kMembership, 0) == 0) name = name.substr(std::string(kMembership).size());
    if (r == "http://purl.imsglobal.org/vocab/lis/v2/membership/Instructor#TeachingAssistant" ||
        name == "TeachingAssistant")
      assistant = true;
    else if (name == "Instructor")
      instructor = true;
    else if (name == "Learner")
      learner = true;
  }
  if (assistant) return LaunchRole::assistant;
  if (instructor) return LaunchRole::instructor;
  return learner ? LaunchRole::learner : LaunchRole::none;
}

const char* to_string(LaunchRole role) {
  switch (role) {
    case LaunchRole::none: return "none";
    case LaunchRole::learner: return "learner";
    case LaunchRole::assistant: return "assistant";
    case LaunchRole::instructor: return "instructor";
  }
  return "none";
}

// ---------------------------------------------------------------- claims

LtiLaunch check_launch_claims(const json& c, const LtiPlatform& platform, const std::string& nonce, std::int64_t now_s) {
  LtiLaunch l;
  l.platform_id = platform.id;
  // Security Framework §5.1.3: iss, aud/azp, exp, iat, nonce.
  l.issuer = required_string(c, "iss", "issuer", 2000);
  if (l.issuer != platform.issuer)
    throw LtiError("the launch comes from issuer " + config::excerpt(l.issuer, 100) + ", not the registered " +
                   platform.issuer);
  if (!c.contains("aud")) throw LtiError("the launch has no audience (aud)");
  std::vector<std::string> aud;
  if (c["aud"].is_string()) aud.push_back(c["aud"]);
  else if (c["aud"].is_array())
    for (const auto& a : c["aud"])
      if (a.is_string()) aud.push_back(a);
  if (std::find(aud.begin(), aud.end(), platform.client_id) == aud.end())
    throw LtiError("the launch is addressed to another tool (aud does not hold this tool's client id " +
                   platform.client_id + ")");
  if (c.contains("azp") && c["azp"] != platform.client_id)
    throw LtiError("the launch's authorized party (azp) is not this tool's client id");
  if (aud.size() > 1 && !c.contains("azp"))
    throw LtiError("the launch has several audiences and no authorized party (azp)");
  const std::int64_t exp = required_time(c, "exp");
  const std::int64_t iat = required_time(c, "iat");
  if (exp + kSkewS < now_s) throw LtiError("the launch has expired (exp " + std::to_string(now_s - exp) + " s ago)");
  if (iat - kSkewS > now_s) throw LtiError("the launch was issued in the future (iat); check the platform's clock");
  if (iat + kMaxTokenAgeS < now_s) throw LtiError("the launch was issued more than an hour ago (iat)");
  if (!c.contains("nonce") || !c["nonce"].is_string() || c["nonce"] != nonce)
    throw LtiError("the launch's nonce is not the one this tool sent for it");
  // LTI 1.3 Core §5.3: the required message claims.
  l.message_type = required_string(c, lti_claim::message_type, "message type");
  if (l.message_type != "LtiResourceLinkRequest" && l.message_type != "LtiDeepLinkingRequest")
    throw LtiError("the launch's message type " + config::excerpt(l.message_type, 60) +
                   " is not one this tool takes (LtiResourceLinkRequest, LtiDeepLinkingRequest)");
  const std::string version = required_string(c, lti_claim::version, "LTI version");
  if (version != "1.3.0") throw LtiError("the launch is LTI version " + config::excerpt(version, 20) + ", not 1.3.0");
  l.deployment_id = required_string(c, lti_claim::deployment_id, "deployment id");
  if (std::find(platform.deployment_ids.begin(), platform.deployment_ids.end(), l.deployment_id) ==
      platform.deployment_ids.end())
    throw LtiError("the deployment " + config::excerpt(l.deployment_id, 100) + " is not registered for " + platform.name +
                   ": an administrator adds it to the platform first");
  l.subject = required_string(c, "sub", "user (sub); anonymous launches are not taken");
  if (!c.contains(lti_claim::roles) || !c[lti_claim::roles].is_array())
    throw LtiError(std::string("the launch has no roles (claim ") + lti_claim::roles + ")");
  for (const auto& r : c[lti_claim::roles]) {
    if (!r.is_string()) throw LtiError("the launch's roles must be strings");
    if (l.roles.size() < 50) l.roles.push_back(config::excerpt(r.get<std::string>(), 300));
  }
  if (l.message_type == "LtiResourceLinkRequest") {
    l.target_link_uri = required_string(c, lti_claim::target_link_uri, "target link", 2000);
    const json& rl = c.contains(lti_claim::resource_link) ? c[lti_claim::resource_link] : json();
    if (!rl.is_object() || !rl.contains("id") || !rl["id"].is_string() || rl["id"].get_ref<const std::string&>().empty())
      throw LtiError(std::string("the launch has no resource link id (claim ") + lti_claim::resource_link + ")");
    l.resource_link_id = config::excerpt(rl["id"].get<std::string>(), kMaxId - 3);
    l.resource_link_title = optional_string(rl, "title");
  } else {
    const json& dl = c.contains(lti_claim::deep_linking) ? c[lti_claim::deep_linking] : json();
    if (!optional_url(dl, "deep_link_return_url"))
      throw LtiError(std::string("the deep linking request has no deep_link_return_url (claim ") +
                     lti_claim::deep_linking + ")");
    l.deep_linking_settings = dl;
  }
  if (c.contains(lti_claim::custom) && c[lti_claim::custom].is_object() && c[lti_claim::custom].size() <= 100)
    l.custom = c[lti_claim::custom];
  if (c.contains(lti_claim::context)) {
    const json& ctx = c[lti_claim::context];
    if (!ctx.is_object() || !ctx.contains("id") || !ctx["id"].is_string() || ctx["id"].get_ref<const std::string&>().empty())
      throw LtiError("the launch's context has no id");
    l.context_id = config::excerpt(ctx["id"].get<std::string>(), kMaxId - 3);
    l.context_title = optional_string(ctx, "title");
    l.context_label = optional_string(ctx, "label");
  }
  l.name = optional_string(c, "name");
  l.given_name = optional_string(c, "given_name");
  l.family_name = optional_string(c, "family_name");
  l.email = optional_string(c, "email", 320);
  if (c.contains(lti_claim::nrps)) l.memberships_url = optional_url(c[lti_claim::nrps], "context_memberships_url");
  if (c.contains(lti_claim::ags)) {
    l.lineitems_url = optional_url(c[lti_claim::ags], "lineitems");
    l.lineitem_url = optional_url(c[lti_claim::ags], "lineitem");
  }
  return l;
}

// ---------------------------------------------------------------- tool keys

ToolKeys::ToolKeys(LtiStore& store, std::chrono::seconds lead) : store_(store), lead_ms_(lead.count() * 1000) {}

void ToolKeys::load() {
  keys_ = store_.tool_keys();
  for (const auto& k : keys_)
    if (!parsed_.count(k.kid)) parsed_[k.kid] = std::make_shared<const RsaKey>(RsaKey::from_private_pem(k.private_pem));
}

json ToolKeys::jwks(std::int64_t now_ms) {
  signing_key(now_ms);   // there is always one, and retired keys are swept
  std::lock_guard lock(mutex_);
  json keys = json::array();
  for (const auto& k : keys_)
    if (!k.retired_at_ms || *k.retired_at_ms + kKeepRetiredMs >= now_ms) keys.push_back(parsed_.at(k.kid)->public_jwk(k.kid));
  return {{"keys", keys}};
}

std::pair<std::string, std::shared_ptr<const RsaKey>> ToolKeys::signing_key(std::int64_t now_ms) {
  std::lock_guard lock(mutex_);
  if (keys_.empty()) load();
  if (keys_.empty()) {
    RsaKey key = RsaKey::generate(2048);
    store_.add_tool_key({key.thumbprint(), key.private_pem(), now_ms, now_ms, std::nullopt});
    load();
  }
  const LtiToolKey* signer = nullptr;
  for (const auto& k : keys_)   // oldest first: the last whose time has come
    if (k.active_from_ms <= now_ms) signer = &k;
  if (!signer) signer = &keys_.front();
  // Once a newer key signs, the older ones retire (and are forgotten an hour later).
  bool older_live = false;
  for (const auto& k : keys_)
    if (k.created_at_ms < signer->created_at_ms && (!k.retired_at_ms || *k.retired_at_ms + kKeepRetiredMs < now_ms))
      older_live = true;
  if (older_live) {
    const std::string kid = signer->kid;
    store_.retire_tool_keys(signer->created_at_ms, now_ms, now_ms - kKeepRetiredMs);
    load();
    for (const auto& k : keys_)
      if (k.kid == kid) signer = &k;
  }
  return {signer->kid, parsed_.at(signer->kid)};
}

std::string ToolKeys::rotate(std::int64_t now_ms) {
  RsaKey key = RsaKey::generate(2048);
  const std::string kid = key.thumbprint();
  std::lock_guard lock(mutex_);
  store_.add_tool_key({kid, key.private_pem(), now_ms, now_ms + lead_ms_, std::nullopt});
  load();
  return kid;
}

// ---------------------------------------------------------------- the tool

LtiTool::LtiTool(Store& store, const ServerOptions& options, std::shared_ptr<HttpClient> http)
    : store_(store), options_(options), http_(std::move(http)),
      keys_(store.lti(), std::chrono::seconds(static_cast<long>(options.lti_key_lead_s))) {
  init_crypto();
}

std::string LtiTool::state_cookie_name(const std::string& state) { return "mlab_lti_" + hex_hash(state, 8); }

void LtiTool::check_platform(const LtiPlatform& p) const {
  const std::vector<std::string> insecure = split_list(options_.lti_insecure_platform_hosts);
  auto text = [](const std::string& v, const char* field, std::size_t max) {
    if (v.empty() || v.size() > max)
      throw LtiError(std::string(field) + ": must be 1 to " + std::to_string(max) + " characters");
  };
  text(p.name, "name", kMaxText);
  text(p.issuer, "issuer", 2000);
  text(p.client_id, "client_id", kMaxId);
  const std::pair<const char*, const std::string*> urls[] = {{"issuer", &p.issuer},
                                                             {"auth_endpoint", &p.auth_endpoint},
                                                             {"token_endpoint", &p.token_endpoint},
                                                             {"jwks_url", &p.jwks_url}};
  for (const auto& [field, url] : urls)
    if (const std::string why = check_outgoing_url(*url, insecure); !why.empty())
      throw LtiError(std::string(field) + ": " + config::excerpt(*url, 100) + " is not usable: " + why);
  if (p.deployment_ids.empty()) throw LtiError("deployment_ids: at least one deployment id (the LMS shows it)");
  if (p.deployment_ids.size() > 100) throw LtiError("deployment_ids: at most 100");
  for (const auto& d : p.deployment_ids) text(d, "deployment_ids[]", kMaxId);
}

LtiTool::LoginRedirect LtiTool::login(const std::map<std::string, std::string>& params, const std::string& tool_base,
                                      std::int64_t now_ms) {
  auto param = [&](const char* k) {
    auto it = params.find(k);
    return it == params.end() ? std::string() : it->second;
  };
  const std::string iss = param("iss"), hint = param("login_hint"), target = param("target_link_uri");
  if (iss.empty()) throw LtiError("the login names no platform (iss)");
  if (hint.empty()) throw LtiError("the login has no login_hint");
  if (target.empty()) throw LtiError("the login has no target_link_uri");
  if (target != tool_base && target.rfind(tool_base + "/", 0) != 0)
    throw LtiError("the login's target_link_uri is not on this tool (" + tool_base + ")");
  std::vector<LtiPlatform> found = store_.lti().find_platforms(iss);
  const std::string client_id = param("client_id");
  if (!client_id.empty())
    found.erase(std::remove_if(found.begin(), found.end(), [&](const LtiPlatform& p) { return p.client_id != client_id; }),
                found.end());
  if (found.empty())
    throw LtiError("the platform " + config::excerpt(iss, 100) + (client_id.empty() ? "" : " with client id " + config::excerpt(client_id, 60)) +
                   " is not registered with this lab: an administrator registers it first (docs/lti.md)");
  if (found.size() > 1) throw LtiError("the platform " + config::excerpt(iss, 100) + " is registered several times: the login must name its client_id");
  const LtiPlatform& p = found.front();
  if (const std::string dep = param("lti_deployment_id");
      !dep.empty() && std::find(p.deployment_ids.begin(), p.deployment_ids.end(), dep) == p.deployment_ids.end())
    throw LtiError("the deployment " + config::excerpt(dep, 100) + " is not registered for " + p.name);
  // Launches under way are kept ten minutes, at most kMaxLaunchStates of them: past that the
  // oldest go (a real one lives for the second between login and launch, so a flood of logins
  // must outrun that to disturb it), and a flood cannot lock the launches out.
  store_.lti().purge_launch_states(now_ms);
  store_.lti().trim_launch_states(kMaxLaunchStates - 1);
  const std::string state = new_token(), nonce = new_token(), browser = new_token();
  store_.lti().save_launch_state({token_hash(state), token_hash(browser), nonce, p.id, target, now_ms,
                                  now_ms + kStateLifetimeMs});
  std::vector<std::pair<std::string, std::string>> q = {{"scope", "openid"},
                                                        {"response_type", "id_token"},
                                                        {"response_mode", "form_post"},
                                                        {"prompt", "none"},
                                                        {"client_id", p.client_id},
                                                        {"redirect_uri", tool_base + "/lti/launch"},
                                                        {"login_hint", hint},
                                                        {"state", state},
                                                        {"nonce", nonce}};
  if (const std::string m = param("lti_message_hint"); !m.empty()) q.emplace_back("lti_message_hint", m);
  return {with_query(p.auth_endpoint, form_encode(q)), state_cookie_name(state), browser};
}

Jwks LtiTool::platform_keys(const LtiPlatform& p, bool refresh) {
  const auto now = std::chrono::steady_clock::now();
  {
    std::lock_guard lock(cache_mutex_);
    auto it = cache_.find(p.id);
    if (it != cache_.end() && now - it->second.fetched_at < kKeysTtl &&
        (!refresh || now - it->second.fetched_at < kMinRefetch))
      return it->second.keys;
  }
  IncomingResponse res;
  try {
    res = http_->send({"GET", p.jwks_url, {{"Accept", "application/json"}}, ""});
  } catch (const HttpClientError& e) {
    throw LtiError("the platform's key set (" + config::excerpt(p.jwks_url, 100) + ") could not be fetched: " + e.what());
  }
  if (res.status != 200)
    throw LtiError("the platform's key set (" + config::excerpt(p.jwks_url, 100) + ") answered " + std::to_string(res.status));
  Jwks keys;
  try {
    keys = Jwks::parse(config::parse_json_text(res.body));
  } catch (const std::exception& e) {
    throw LtiError("the platform's key set (" + config::excerpt(p.jwks_url, 100) + ") is not a JWKS: " + e.what());
  }
  std::lock_guard lock(cache_mutex_);
  auto& c = cache_[p.id];
  c.keys = keys;
  c.fetched_at = now;
  return keys;
}

LtiLaunch LtiTool::launch(const std::string& id_token, const std::string& state,
                          const std::function<std::string(const std::string&)>& cookie, std::int64_t now_ms) {
  if (state.empty() || state.size() > 200) throw LtiError("the launch carries no state");
  if (id_token.empty()) throw LtiError("the launch carries no id_token");
  const auto st = store_.lti().take_launch_state(token_hash(state));
  if (!st || st->expires_at_ms < now_ms)
    throw LtiError("this launch is unknown, has expired or was used already: open the lab again from the LMS");
  const std::string browser = cookie(state_cookie_name(state));
  if (browser.empty() || token_hash(browser) != st->browser_hash)
    throw LtiError("this launch did not come back to the browser that began it (the browser may block the lab's "
                   "cookies inside the LMS: open the lab in a new window)");
  const auto platform = store_.lti().get_platform(st->platform_id);
  if (!platform) throw LtiError("the platform of this launch is no longer registered");
  VerifiedJwt v;
  try {
    bool unknown = false;
    try {
      v = verify_jwt(id_token, platform_keys(*platform, false), &unknown);
    } catch (const JwtError&) {
      if (!unknown) throw;
      v = verify_jwt(id_token, platform_keys(*platform, true));   // the platform may have rotated its keys
    }
  } catch (const JwtError& e) {
    throw LtiError(std::string("the launch's id_token is refused: ") + e.what());
  }
  return check_launch_claims(v.claims, *platform, st->nonce, now_ms / 1000);
}

std::int64_t LtiTool::lti_user(const std::string& issuer, const std::string& subject, const std::string& name,
                               const std::string& email, std::int64_t now_ms, bool* made) {
  LtiStore& lti = store_.lti();
  if (made) *made = false;
  if (auto id = lti.find_lti_user(issuer, subject)) {
    lti.update_lti_user(issuer, subject, name, email);
    return *id;
  }
  if (made) *made = true;
  try {
    return lti.create_lti_user(issuer, subject, "lti-" + hex_hash(issuer + "\n" + subject, 8), name, email, now_ms);
  } catch (const StoreError&) {
    // made meanwhile by another server process on the same database: that one is the user
    if (auto id = lti.find_lti_user(issuer, subject)) {
      if (made) *made = false;
      return *id;
    }
    throw;
  }
}

// ---------------------------------------------------------------- services

std::string LtiTool::access_token(const LtiPlatform& p, const std::vector<std::string>& scopes, std::int64_t now_ms) {
  std::string scope;
  for (const auto& sc : scopes) scope += (scope.empty() ? "" : " ") + sc;
  {
    std::lock_guard lock(cache_mutex_);
    auto it = tokens_.find({p.id, scope});
    if (it != tokens_.end() && it->second.expires_at_ms > now_ms + 60'000) return it->second.token;
  }
  // RFC 7523 §2.2 and the Security Framework §4.1: the tool authenticates with a JWT it signs.
  const auto [kid, key] = keys_.signing_key(now_ms);
  const std::int64_t now_s = now_ms / 1000;
  const json assertion = {{"iss", p.client_id}, {"sub", p.client_id}, {"aud", p.token_endpoint},
                          {"iat", now_s},       {"exp", now_s + 300},  {"jti", new_token()}};
  const std::string body = form_encode({{"grant_type", "client_credentials"},
                                        {"client_assertion_type", "urn:ietf:params:oauth:client-assertion-type:jwt-bearer"},
                                        {"client_assertion", sign_jwt(assertion, *key, kid)},
                                        {"scope", scope}});
  IncomingResponse res;
  try {
    res = http_->send({"POST", p.token_endpoint,
                       {{"Content-Type", "application/x-www-form-urlencoded"}, {"Accept", "application/json"}}, body});
  } catch (const HttpClientError& e) {
    throw LtiError("the LMS's token endpoint could not be reached: " + std::string(e.what()));
  }
  if (res.status != 200)
    throw LtiError("the LMS's token endpoint answered " + std::to_string(res.status) + ": " + body_excerpt(res.body, 200));
  json j;
  try {
    j = config::parse_json_text(res.body);
  } catch (const std::exception&) {
    throw LtiError("the LMS's token endpoint answered something that is not JSON");
  }
  if (!j.is_object() || !j.contains("access_token") || !j["access_token"].is_string())
    throw LtiError("the LMS's token endpoint gave no access_token");
  const double expires_in = j.contains("expires_in") && j["expires_in"].is_number() ? j["expires_in"].get<double>() : 3600.0;
  const std::string token = j["access_token"].get<std::string>();
  if (token.empty() || token.size() > 4096 ||
      std::any_of(token.begin(), token.end(), [](char ch) { return ch < 0x21 || ch > 0x7e; }))
    throw LtiError("the LMS's token endpoint gave an access_token this tool will not put in a header");
  CachedToken t{token, now_ms + static_cast<std::int64_t>(std::clamp(expires_in, 0.0, 86400.0) * 1000)};
  std::lock_guard lock(cache_mutex_);
  tokens_[{p.id, scope}] = t;
  return t.token;
}

void LtiTool::forget_tokens(std::int64_t platform_id) {
  std::lock_guard lock(cache_mutex_);
  for (auto it = tokens_.begin(); it != tokens_.end();) it = it->first.first == platform_id ? tokens_.erase(it) : std::next(it);
}

void LtiTool::forget_platform(std::int64_t platform_id) {
  forget_tokens(platform_id);
  std::lock_guard lock(cache_mutex_);
  cache_.erase(platform_id);
}

namespace {

constexpr const char* kNrpsScope = "https://purl.imsglobal.org/spec/lti-nrps/scope/contextmembership.readonly";
constexpr const char* kNrpsMedia = "application/vnd.ims.lti-nrps.v2.membershipcontainer+json";
constexpr int kMaxRosterPages = 100;
constexpr int kMaxRosterMembers = 20000;

// The rel="next" target of a Link header (RFC 8288), or "".
std::string next_link(const std::string& header) {
  std::size_t at = 0;
  while (at < header.size()) {
    const auto open = header.find('<', at);
    if (open == std::string::npos) return "";
    const auto close = header.find('>', open);
    if (close == std::string::npos) return "";
    auto end = header.find('<', close);   // the parameters of this link run to the next one
    const std::string params = header.substr(close + 1, end == std::string::npos ? std::string::npos : end - close - 1);
    if (params.find("rel=\"next\"") != std::string::npos || params.find("rel=next") != std::string::npos)
      return header.substr(open + 1, close - open - 1);
    at = close + 1;
  }
  return "";
}

}  // namespace

LtiTool::RosterSync LtiTool::sync_roster(std::int64_t course_id, std::int64_t now_ms) {
  LtiStore& lti = store_.lti();
  auto& courses = store_.courses();
  const auto ctx = lti.context_of_course(course_id);
  if (!ctx) throw LtiError("this course was not made from an LMS course: it has no roster to sync");
  if (!ctx->memberships_url)
    throw LtiError("the LMS has not offered this course's roster (no Names and Role Provisioning Services in its launches)");
  const auto platform = lti.get_platform(ctx->platform_id);
  if (!platform) throw LtiError("the LMS of this course is no longer registered");
  const auto course = courses.get_course(course_id);
  const std::string token = access_token(*platform, {kNrpsScope}, now_ms);
  RosterSync out;
  std::set<std::string> listed_learners;
  std::string url = *ctx->memberships_url;
  while (!url.empty()) {
    if (++out.pages > kMaxRosterPages) throw LtiError("the roster has more than " + std::to_string(kMaxRosterPages) + " pages");
    IncomingResponse res;
    try {
      res = http_->send({"GET", url, {{"Authorization", "Bearer " + token}, {"Accept", kNrpsMedia}}, ""});
    } catch (const HttpClientError& e) {
      throw LtiError("the LMS's roster could not be fetched: " + std::string(e.what()));
    }
    if (res.status != 200)
      throw LtiError("the LMS's roster answered " + std::to_string(res.status) + ": " + body_excerpt(res.body, 200));
    json page;
    try {
      page = config::parse_json_text(res.body);
    } catch (const std::exception&) {
      throw LtiError("the LMS's roster is not JSON");
    }
    if (!page.is_object() || !page.contains("members") || !page["members"].is_array())
      throw LtiError("the LMS's roster page has no members list");
    for (const auto& m : page["members"]) {
      if (++out.members > kMaxRosterMembers) throw LtiError("the roster has more than " + std::to_string(kMaxRosterMembers) + " members");
      if (!m.is_object() || !m.contains("user_id") || !m["user_id"].is_string()) continue;
      const std::string subject = config::excerpt(m["user_id"].get<std::string>(), 255);
      std::vector<std::string> roles;
      if (m.contains("roles") && m["roles"].is_array())
        for (const auto& r : m["roles"])
          if (r.is_string()) roles.push_back(r);
      const std::string status = m.value("status", std::string("Active"));
      const LaunchRole role = launch_role(roles);
      const std::string name = optional_string(m, "name"), email = optional_string(m, "email", 320);
      if (role == LaunchRole::learner) {
        if (status != "Active") continue;   // counted below as dropped when enrolled
        listed_learners.insert(subject);
        const std::int64_t user = lti_user(platform->issuer, subject, name, email, now_ms);
        if (courses.enrol(course_id, user, now_ms)) ++out.enrolled;
        else ++out.already;
      } else if ((role == LaunchRole::instructor || role == LaunchRole::assistant) && status == "Active") {
        const std::int64_t user = lti_user(platform->issuer, subject, name, email, now_ms);
        if (course && course->instructor_id != user)
          courses.set_course_staff(course_id, user,
                                   role == LaunchRole::instructor ? CourseRole::instructor : CourseRole::assistant, now_ms);
        ++out.staff;
      }
    }
    url = next_link(res.header("link"));
  }
  // Learners of this LMS who are enrolled but no longer listed as active: dropped.
  for (const auto& u : courses.course_students(course_id)) {
    const auto id = lti.lti_identity(u.id);
    if (!id || id->first != platform->issuer || listed_learners.count(id->second)) continue;
    courses.unenrol(course_id, u.id);
    ++out.dropped;
    out.dropped_users.push_back(u.username);
  }
  return out;
}

// ---------------------------------------------------------------- provisioning

LtiSignIn LtiTool::provision(const LtiLaunch& l, std::int64_t now_ms) {
  // One at a time: the first launches of a class come together (and a double click sends the
  // same one twice); finding and making the user, the course and the roles is a few
  // milliseconds, and two at once would make two of them or fail on the second.
  std::lock_guard lock(provision_mutex_);
  LtiSignIn out;
  out.role = l.role();
  LtiStore& lti = store_.lti();
  // The user: one per (issuer, sub), named lti-<hash> (a user name is public in the lab).
  out.user_id = lti_user(l.issuer, l.subject, l.name, l.email, now_ms, &out.new_user);
  if (l.context_id.empty()) return out;
  auto& courses = store_.courses();
  auto ctx = lti.find_context(l.platform_id, l.context_id);
  if (ctx && !courses.get_course(ctx->course_id)) ctx.reset();   // its course was deleted
  if (!ctx) {
    if (out.role != LaunchRole::instructor)
      throw LtiError("the course " + (l.context_title.empty() ? l.context_id : l.context_title) +
                     " is not set up in the lab yet: its instructor opens the lab from the course once first");
    const std::string title = !l.context_title.empty() ? l.context_title
                              : !l.context_label.empty() ? l.context_label
                                                         : "LMS course " + config::excerpt(l.context_id, 60);
    const std::int64_t course = courses.create_course(title, out.user_id, new_join_code, now_ms);
    ctx = LtiContext{l.platform_id, l.context_id, l.deployment_id, course, l.context_title, l.context_label, {}, {}};
  }
  ctx->deployment_id = l.deployment_id;
  ctx->title = l.context_title;
  ctx->label = l.context_label;
  if (l.memberships_url) ctx->memberships_url = l.memberships_url;
  if (l.lineitems_url) ctx->lineitems_url = l.lineitems_url;
  lti.save_context(*ctx);
  out.course_id = ctx->course_id;
  const auto course = courses.get_course(ctx->course_id);
  switch (out.role) {
    case LaunchRole::instructor:
      if (course && course->instructor_id != out.user_id)
        courses.set_course_staff(ctx->course_id, out.user_id, CourseRole::instructor, now_ms);
      break;
    case LaunchRole::assistant:
      courses.set_course_staff(ctx->course_id, out.user_id, CourseRole::assistant, now_ms);
      break;
    case LaunchRole::learner:
      courses.remove_course_staff(ctx->course_id, out.user_id);   // the LMS says learner now
      courses.enrol(ctx->course_id, out.user_id, now_ms);
      break;
    case LaunchRole::none:
      throw LtiError("your roles in this course give no access to the lab (it takes Learner, Instructor and "
                     "TeachingAssistant)");
  }
  return out;
}

}  // namespace maglev::server
