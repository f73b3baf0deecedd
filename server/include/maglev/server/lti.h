// The lab as an LTI 1.3 tool (docs/lti.md; 1EdTech LTI 1.3 Core and Security Framework 1.0).
//
// Keys. The tool signs with RSA keys of its own (ToolKeys), published at GET /lti/jwks with
// their RFC 7638 thumbprint as kid. A rotation publishes a new key at once and signs with it only
// after lti_key_lead_s, so that platforms that cache the set have fetched it; the keys it
// replaces stay published an hour more (the longest lifetime of what the tool signs), then go.
//
// Launch (OIDC third-party initiated login, Security Framework §5.1.1):
//   1. login(): the platform sends the browser to /lti/login with iss, login_hint and
//      target_link_uri; the tool finds the registered platform, makes a random state and nonce,
//      keeps their hashes with a hash of a random value it puts in a cookie of this browser, and
//      sends the browser to the platform's authorization endpoint.
//   2. launch(): the platform posts id_token and state to /lti/launch. The state is taken
//      (single-use) and must come back to the browser whose cookie matches; the id_token is
//      verified (RS256 only) against the platform's JWKS (cached; fetched again once on an
//      unknown kid), and its claims checked (check_launch_claims).
// Provisioning (provision()): the user of (iss, sub) is found or made (never with a global role
// above student), the LMS context is mapped to a lab course, and the LTI roles to the course's:
// Instructor → instructor of it, TeachingAssistant → assistant, Learner → enrolled student.
#pragma once

#include "maglev/server/course_store.h"
#include "maglev/server/http_client.h"
#include "maglev/server/jwt.h"
#include "maglev/server/lti_store.h"
#include "maglev/server/options.h"

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace maglev::server {

// The tag and resource id of an assignment's line item in an LMS (AGS), and the custom parameter
// of the resource links the lab makes (Deep Linking) that names the assignment.
std::string lti_tag(std::int64_t assignment_id);
inline constexpr const char* kAssignmentParameter = "maglev_assignment_id";

// A refused login or launch; the message says what was wrong (it is shown to the user).
class LtiError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

namespace lti_claim {
inline constexpr const char* message_type = "https://purl.imsglobal.org/spec/lti/claim/message_type";
inline constexpr const char* version = "https://purl.imsglobal.org/spec/lti/claim/version";
inline constexpr const char* deployment_id = "https://purl.imsglobal.org/spec/lti/claim/deployment_id";
inline constexpr const char* target_link_uri = "https://purl.imsglobal.org/spec/lti/claim/target_link_uri";
inline constexpr const char* resource_link = "https://purl.imsglobal.org/spec/lti/claim/resource_link";
inline constexpr const char* roles = "https://purl.imsglobal.org/spec/lti/claim/roles";
inline constexpr const char* context = "https://purl.imsglobal.org/spec/lti/claim/context";
inline constexpr const char* nrps = "https://purl.imsglobal.org/spec/lti-nrps/claim/namesroleservice";
inline constexpr const char* ags = "https://purl.imsglobal.org/spec/lti-ags/claim/endpoint";
inline constexpr const char* deep_linking = "https://purl.imsglobal.org/spec/lti-dl/claim/deep_linking_settings";
inline constexpr const char* custom = "https://purl.imsglobal.org/spec/lti/claim/custom";
inline constexpr const char* content_items = "https://purl.imsglobal.org/spec/lti-dl/claim/content_items";
inline constexpr const char* dl_data = "https://purl.imsglobal.org/spec/lti-dl/claim/data";
inline constexpr const char* dl_msg = "https://purl.imsglobal.org/spec/lti-dl/claim/msg";
}  // namespace lti_claim

// The role a launch gives in its course (the highest of its LTI roles), if any.
enum class LaunchRole { none, learner, assistant, instructor };
LaunchRole launch_role(const std::vector<std::string>& roles);
const char* to_string(LaunchRole role);

struct LtiLaunch {
  std::int64_t platform_id = 0;
  std::string issuer, deployment_id, message_type, subject;
  std::string name, given_name, family_name, email;
  std::vector<std::string> roles;
  std::string context_id, context_title, context_label;      // empty id: no context
  std::string resource_link_id, resource_link_title;
  std::string target_link_uri;
  std::optional<std::string> memberships_url, lineitems_url, lineitem_url;
  nlohmann::json deep_linking_settings;                       // null unless a deep linking request
  nlohmann::json custom;                                      // the custom claim (an object), or null
  LaunchRole role() const { return launch_role(roles); }
};

// The claims of a verified id_token against the platform and the launch's nonce, at now_s (Unix
// seconds; 60 s of clock skew allowed). Throws LtiError naming the claim that is wrong.
LtiLaunch check_launch_claims(const nlohmann::json& claims, const LtiPlatform& platform, const std::string& nonce,
                              std::int64_t now_s);

// The tool's signing keys (see the top). Thread-safe.
class ToolKeys {
 public:
  ToolKeys(LtiStore& store, std::chrono::seconds lead);
  // The published set: every key not yet forgotten.
  nlohmann::json jwks(std::int64_t now_ms);
  // The key that signs now (the newest whose active time has come), with its kid. Makes the
  // first key on first use (active at once: nothing can have cached an empty set).
  std::pair<std::string, std::shared_ptr<const RsaKey>> signing_key(std::int64_t now_ms);
  // Publishes a new key now, signing from now + lead. Returns its kid.
  std::string rotate(std::int64_t now_ms);
  static constexpr std::int64_t kKeepRetiredMs = 3600 * 1000;   // an hour after it stops signing

 private:
  void load();   // with mutex_ held
  LtiStore& store_;
  std::int64_t lead_ms_;
  std::mutex mutex_;
  std::vector<LtiToolKey> keys_;
  std::map<std::string, std::shared_ptr<const RsaKey>> parsed_;
};

// What a successful launch signs in: the user, and the course it lands in (0: none).
struct LtiSignIn {
  std::int64_t user_id = 0;
  std::int64_t course_id = 0;
  LaunchRole role = LaunchRole::none;
  bool new_user = false;
};

class LtiTool {
 public:
  LtiTool(Store& store, const ServerOptions& options, std::shared_ptr<HttpClient> http);

  ToolKeys& keys() { return keys_; }
  HttpClient& http() { return *http_; }

  // Step 1. `params`: the login request's query or form fields; `tool_base`: the tool's origin
  // (https://lab.example.edu). Returns the URL to send the browser to and the state cookie to set.
  struct LoginRedirect {
    std::string location;
    std::string cookie_name, cookie_value;
  };
  LoginRedirect login(const std::map<std::string, std::string>& params, const std::string& tool_base,
                      std::int64_t now_ms);
  // Step 2. `cookie(name)` reads a cookie of the request ("" when absent). Throws LtiError.
  LtiLaunch launch(const std::string& id_token, const std::string& state,
                   const std::function<std::string(const std::string&)>& cookie, std::int64_t now_ms);
  // The lab user, course and course role of a verified launch (see the top). Throws LtiError
  // for a launch the lab cannot place (a learner in a course no instructor has opened yet).
  LtiSignIn provision(const LtiLaunch& launch, std::int64_t now_ms);

  // LTI Advantage services. An access token of the platform for `scopes` (OAuth 2.0 client
  // credentials with a JWT assertion the tool signs, RFC 7523), cached until a minute before it
  // expires. Throws LtiError naming the platform's answer.
  std::string access_token(const LtiPlatform& platform, const std::vector<std::string>& scopes, std::int64_t now_ms);
  // Drops the platform's cached tokens (it answered 401).
  void forget_tokens(std::int64_t platform_id);
  // Drops everything cached of a platform (registered or removed).
  void forget_platform(std::int64_t platform_id);

  // Names and Role Provisioning Services 2.0: the course's roster from its LMS context (every
  // page, following Link rel="next"): active learners are enrolled (their lab users made when
  // new), instructors and teaching assistants get their course role, and learners the LMS lists
  // as inactive or deleted, or no longer lists, are dropped (unenrolled). Students who joined
  // with a join code are left alone. Throws LtiError (the course has no LMS context, the LMS
  // refused or is unreachable).
  struct RosterSync {
    int pages = 0, members = 0, enrolled = 0, already = 0, staff = 0, dropped = 0;
    std::vector<std::string> dropped_users;
  };
  RosterSync sync_roster(std::int64_t course_id, std::int64_t now_ms);

  // Deep Linking 2.0 (docs/lti.md). begin_deep_link keeps an instructor's deep linking request
  // (the launch's settings, course and deployment) for kDeepLinkLifetimeMs and returns the token
  // that names it in the page's address; throws LtiError for a request the lab cannot answer (no
  // course, not an instructor of it, no ltiResourceLink accepted). answer_deep_link signs the
  // LtiDeepLinkingResponse for the chosen assignment, with its line item (none chosen: an empty
  // answer, the instructor cancelled); the caller takes the request first (single use).
  std::string begin_deep_link(const LtiLaunch& launch, const LtiSignIn& who, std::int64_t now_ms);
  struct DeepLinkAnswer {
    std::string return_url;   // where the browser posts the JWT (checked: https, or a listed test host)
    std::string jwt;
    std::string message;      // what the lab tells the instructor
  };
  DeepLinkAnswer answer_deep_link(const LtiDeepLink& request, const AssignmentRecord* assignment,
                                  const std::string& tool_base, std::int64_t now_ms);
  static constexpr std::int64_t kDeepLinkLifetimeMs = 30 * 60 * 1000;
  // The assignment a resource-link launch opens: the one its custom parameter names, else the one
  // recorded for its resource link, if it is an assignment of `course_id`. Records the link, and
  // the line item the LMS coupled to it (the AGS claim's lineitem), for that assignment.
  std::optional<std::int64_t> launch_assignment(const LtiLaunch& launch, std::int64_t course_id);

  // The name of the state cookie of a state (one per launch under way, so tabs do not clash).
  static std::string state_cookie_name(const std::string& state);
  static constexpr std::int64_t kStateLifetimeMs = 10 * 60 * 1000;

  // A registration checked (names each bad field), before it is stored.
  void check_platform(const LtiPlatform& platform) const;

 private:
  Jwks platform_keys(const LtiPlatform& platform, bool refresh);

  Store& store_;
  const ServerOptions& options_;
  std::shared_ptr<HttpClient> http_;
  ToolKeys keys_;
  struct CachedKeys {
    Jwks keys;
    std::chrono::steady_clock::time_point fetched_at{};
  };
  std::mutex provision_mutex_;   // provision() one at a time
  std::mutex cache_mutex_;
  std::map<std::int64_t, CachedKeys> cache_;   // by platform id
  struct CachedToken {
    std::string token;
    std::int64_t expires_at_ms = 0;
  };
  std::map<std::pair<std::int64_t, std::string>, CachedToken> tokens_;   // by platform id and scopes (cache_mutex_)
  // A user for an LMS user: found, or made (no password, role student).
  std::int64_t lti_user(const std::string& issuer, const std::string& subject, const std::string& name,
                        const std::string& email, std::int64_t now_ms, bool* made = nullptr);
};

}  // namespace maglev::server
