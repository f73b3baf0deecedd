// What the LTI 1.3 tool keeps (migrations/0004_lti.sql, docs/lti.md): the registered platforms
// and their deployments, the tool's signing keys, the launches under way, and the users and
// courses that launches made. Reached as Store::lti(); the implementation (SQLite and
// PostgreSQL) is sql_lti_store.cpp. Every method throws StoreError.
#pragma once

#include "maglev/server/store.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace maglev::server {

struct LtiPlatform {
  std::int64_t id = 0;
  std::string name;
  std::string issuer;
  std::string client_id;
  std::string auth_endpoint;
  std::string token_endpoint;
  std::string jwks_url;
  std::vector<std::string> deployment_ids;
  std::int64_t created_at_ms = 0;
};

struct LtiToolKey {
  std::string kid;
  std::string private_pem;
  std::int64_t created_at_ms = 0;
  std::int64_t active_from_ms = 0;
  std::optional<std::int64_t> retired_at_ms;
};

// An OIDC login waiting for its launch.
struct LtiLaunchState {
  std::string state_hash;     // hash of the state the platform brings back
  std::string browser_hash;   // hash of the value of the browser's state cookie
  std::string nonce;
  std::int64_t platform_id = 0;
  std::string target_link_uri;
  std::int64_t created_at_ms = 0;
  std::int64_t expires_at_ms = 0;
};

struct LtiContext {
  std::int64_t platform_id = 0;
  std::string context_id;
  std::string deployment_id;
  std::int64_t course_id = 0;
  std::string title, label;
  std::optional<std::string> memberships_url, lineitems_url;
};

// A deep linking request waiting for the instructor's choice (migrations/0005).
struct LtiDeepLink {
  std::string token_hash;
  std::int64_t user_id = 0;
  std::int64_t platform_id = 0;
  std::string deployment_id;
  std::int64_t course_id = 0;
  nlohmann::json settings;   // the deep_linking_settings claim
  std::int64_t created_at_ms = 0;
  std::int64_t expires_at_ms = 0;
};

// A score waiting in (or gone through) the outbox.
struct OutboxScore {
  std::int64_t id = 0;
  std::int64_t assignment_id = 0;
  std::int64_t student_id = 0;
  nlohmann::json score;          // the AGS score body
  std::string state = "pending";   // pending | sent | failed
  int attempts = 0;
  std::int64_t next_attempt_at_ms = 0;
  std::string last_error;
  std::int64_t created_at_ms = 0;
  std::optional<std::int64_t> sent_at_ms;
};

class LtiStore {
 public:
  virtual ~LtiStore() = default;

  // platforms. create_platform throws StoreError ("already registered") for an (issuer,
  // client_id) pair that exists.
  virtual std::int64_t create_platform(const LtiPlatform& platform) = 0;
  virtual std::vector<LtiPlatform> list_platforms() = 0;
  virtual std::optional<LtiPlatform> get_platform(std::int64_t id) = 0;
  // The platforms of an issuer (one per client id), for a login that names only the issuer.
  virtual std::vector<LtiPlatform> find_platforms(const std::string& issuer) = 0;
  // Replaces the deployment ids.
  virtual void set_deployments(std::int64_t platform_id, const std::vector<std::string>& deployment_ids) = 0;
  virtual bool delete_platform(std::int64_t id) = 0;

  // the tool's keys, oldest first.
  virtual void add_tool_key(const LtiToolKey& key) = 0;
  virtual std::vector<LtiToolKey> tool_keys() = 0;
  // Retires (at now_ms) the keys made before `created_before_ms` that are not retired yet, and
  // deletes the keys retired before `forget_before_ms`.
  virtual void retire_tool_keys(std::int64_t created_before_ms, std::int64_t now_ms, std::int64_t forget_before_ms) = 0;

  // launches under way: save_launch_state, then take_launch_state deletes and returns it (once);
  // expired ones are deleted by purge_launch_states.
  virtual void save_launch_state(const LtiLaunchState& state) = 0;
  virtual std::optional<LtiLaunchState> take_launch_state(const std::string& state_hash) = 0;
  virtual int purge_launch_states(std::int64_t now_ms) = 0;
  // Deletes the oldest launches under way until at most `keep` remain.
  virtual void trim_launch_states(std::int64_t keep) = 0;
  virtual std::int64_t count_launch_states() = 0;

  // users made by launches
  virtual std::optional<std::int64_t> find_lti_user(const std::string& issuer, const std::string& subject) = 0;
  // Links a new lab user to (issuer, subject) in one transaction with its creation: creates
  // the user (role student, no password: it signs in through the LMS only) named `username`.
  virtual std::int64_t create_lti_user(const std::string& issuer, const std::string& subject,
                                       const std::string& username, const std::string& name,
                                       const std::string& email, std::int64_t now_ms) = 0;
  virtual void update_lti_user(const std::string& issuer, const std::string& subject, const std::string& name,
                               const std::string& email) = 0;
  // The (issuer, subject) of a lab user made by a launch or a roster sync.
  virtual std::optional<std::pair<std::string, std::string>> lti_identity(std::int64_t user_id) = 0;
  // The name the LMS gave the user (its name claim), if any.
  virtual std::optional<std::string> lti_name(std::int64_t user_id) = 0;

  // Assignment and Grade Services: line items and the score outbox
  virtual std::optional<std::string> line_item(std::int64_t assignment_id, std::int64_t platform_id) = 0;
  virtual void save_line_item(std::int64_t assignment_id, std::int64_t platform_id, const std::string& url) = 0;
  virtual std::int64_t enqueue_score(const OutboxScore& score) = 0;
  // Pending scores due at now_ms, each the oldest pending one of its (assignment, student), oldest first.
  virtual std::vector<OutboxScore> due_scores(std::int64_t now_ms, int limit) = 0;
  virtual std::optional<std::int64_t> next_score_due_ms() = 0;   // the earliest pending attempt
  virtual void score_sent(std::int64_t id, std::int64_t now_ms) = 0;
  // Another attempt later (the LMS was down or busy), or given up (it refused the score).
  virtual void score_deferred(std::int64_t id, int attempts, std::int64_t next_attempt_at_ms, const std::string& error) = 0;
  virtual void score_failed(std::int64_t id, int attempts, const std::string& error) = 0;
  virtual std::vector<OutboxScore> scores_of(std::int64_t assignment_id) = 0;   // newest first

  // courses made for LMS contexts
  virtual std::optional<LtiContext> find_context(std::int64_t platform_id, const std::string& context_id) = 0;
  virtual void save_context(const LtiContext& context) = 0;   // insert or update (by platform and context)
  virtual std::optional<LtiContext> context_of_course(std::int64_t course_id) = 0;

  // Deep Linking 2.0: requests waiting for the instructor (single-use), and the resource links
  // they made. find_deep_link returns an unexpired request only; take_deep_link deletes it and
  // says whether it was there (a second answer to the same request finds nothing).
  virtual void save_deep_link(const LtiDeepLink& request) = 0;
  virtual std::optional<LtiDeepLink> find_deep_link(const std::string& token_hash, std::int64_t now_ms) = 0;
  virtual bool take_deep_link(const std::string& token_hash) = 0;
  virtual int purge_deep_links(std::int64_t now_ms) = 0;
  virtual void trim_deep_links(std::int64_t user_id, int keep) = 0;   // the user's newest `keep` stay
  virtual std::optional<std::int64_t> resource_link_assignment(std::int64_t platform_id, const std::string& resource_link_id) = 0;
  virtual void save_resource_link(std::int64_t platform_id, const std::string& resource_link_id, std::int64_t assignment_id) = 0;
};

}  // namespace maglev::server
