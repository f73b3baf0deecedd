// The SQL implementation (SQLite and PostgreSQL) of LtiStore (lti_store.h) on SqlStore's connections
// (migrations/0004_lti.sql), written with the query layer of sql.h, for both engines.
#include "maglev/server/lti_store.h"

#include "sql.h"
#include "sql_store.h"

#include <string>

namespace maglev::server::sql {

namespace {

constexpr const char* platform_select =
    "SELECT id, name, issuer, client_id, auth_endpoint, token_endpoint, jwks_url, created_at_ms FROM lti_platforms ";

LtiPlatform read_platform(const Row& s) {
  LtiPlatform p;
  p.id = s.int64(0);
  p.name = s.text(1);
  p.issuer = s.text(2);
  p.client_id = s.text(3);
  p.auth_endpoint = s.text(4);
  p.token_endpoint = s.text(5);
  p.jwks_url = s.text(6);
  p.created_at_ms = s.int64(7);
  return p;
}

LtiToolKey read_key(const Row& s) {
  return {s.text(0), s.text(1), s.int64(2), s.int64(3), s.optional_int64(4)};
}

LtiContext read_context(const Row& s) {
  LtiContext c;
  c.platform_id = s.int64(0);
  c.context_id = s.text(1);
  c.deployment_id = s.text(2);
  c.course_id = s.int64(3);
  c.title = s.text(4);
  c.label = s.text(5);
  c.memberships_url = s.column<std::optional<std::string>>(6);
  c.lineitems_url = s.column<std::optional<std::string>>(7);
  return c;
}

constexpr const char* outbox_select =
    "SELECT o.id, o.assignment_id, o.student_id, o.score, o.state, o.attempts, o.next_attempt_at_ms, "
    "coalesce(o.last_error, ''), o.created_at_ms, o.sent_at_ms FROM lti_score_outbox o ";

OutboxScore read_outbox(const Row& s) {
  OutboxScore o;
  o.id = s.int64(0);
  o.assignment_id = s.int64(1);
  o.student_id = s.int64(2);
  o.score = nlohmann::json::parse(s.text(3));
  o.state = s.text(4);
  o.attempts = static_cast<int>(s.int64(5));
  o.next_attempt_at_ms = s.int64(6);
  o.last_error = s.text(7);
  o.created_at_ms = s.int64(8);
  o.sent_at_ms = s.optional_int64(9);
  return o;
}

class SqlLtiStore final : public LtiStore {
 public:
  SqlLtiStore(Connection& writer, Connection& reader) : writer_(writer), reader_(reader) {}

  std::int64_t create_platform(const LtiPlatform& p) override {
    return guarded("create_platform", [&] {
      auto db = writer_.lock();
      Transaction tx(*db);
      std::int64_t id = 0;
      try {
        id = db->insert(
            "INSERT INTO lti_platforms (name, issuer, client_id, auth_endpoint, token_endpoint, jwks_url, created_at_ms) "
            "VALUES (?, ?, ?, ?, ?, ?, ?)",
            p.name, p.issuer, p.client_id, p.auth_endpoint, p.token_endpoint, p.jwks_url, p.created_at_ms);
      } catch (const Error& e) {
        if (e.failure() == Failure::unique)
          throw StoreError("a platform with this issuer and client id is already registered");
        throw;
      }
      for (const auto& d : p.deployment_ids)
        db->run("INSERT INTO lti_deployments (platform_id, deployment_id) VALUES (?, ?) ON CONFLICT DO NOTHING", id, d);
      tx.commit();
      return id;
    });
  }

  std::vector<LtiPlatform> list_platforms() override {
    return guarded("list_platforms", [&] {
      auto db = reader_.lock();
      auto out = db->all(std::string(platform_select) + "ORDER BY id", read_platform);
      for (auto& p : out) p.deployment_ids = deployments(*db, p.id);
      return out;
    });
  }

  std::optional<LtiPlatform> get_platform(std::int64_t id) override {
    return guarded("get_platform", [&] {
      auto db = reader_.lock();
      auto p = db->first(std::string(platform_select) + "WHERE id = ?", id, read_platform);
      if (p) p->deployment_ids = deployments(*db, p->id);
      return p;
    });
  }

  std::vector<LtiPlatform> find_platforms(const std::string& issuer) override {
    return guarded("find_platforms", [&] {
      auto db = reader_.lock();
      auto out = db->all(std::string(platform_select) + "WHERE issuer = ? ORDER BY id", issuer, read_platform);
      for (auto& p : out) p.deployment_ids = deployments(*db, p.id);
      return out;
    });
  }

  void set_deployments(std::int64_t platform_id, const std::vector<std::string>& ids) override {
    guarded("set_deployments", [&] {
      auto db = writer_.lock();
      Transaction tx(*db);
      db->run("DELETE FROM lti_deployments WHERE platform_id = ?", platform_id);
      for (const auto& d : ids)
        db->run("INSERT INTO lti_deployments (platform_id, deployment_id) VALUES (?, ?) ON CONFLICT DO NOTHING", platform_id, d);
      tx.commit();
    });
  }

  bool delete_platform(std::int64_t id) override {
    return guarded("delete_platform", [&] { return writer_.lock()->run("DELETE FROM lti_platforms WHERE id = ?", id) > 0; });
  }

  void add_tool_key(const LtiToolKey& k) override {
    guarded("add_tool_key", [&] {
      writer_.lock()->run(
          "INSERT INTO lti_tool_keys (kid, private_pem, created_at_ms, active_from_ms, retired_at_ms) VALUES (?, ?, ?, ?, ?)",
          k.kid, k.private_pem, k.created_at_ms, k.active_from_ms, k.retired_at_ms);
    });
  }

  std::vector<LtiToolKey> tool_keys() override {
    return guarded("tool_keys", [&] {
      return reader_.lock()->all(
          "SELECT kid, private_pem, created_at_ms, active_from_ms, retired_at_ms FROM lti_tool_keys "
          "ORDER BY created_at_ms, kid",
          read_key);
    });
  }

  void retire_tool_keys(std::int64_t created_before_ms, std::int64_t now_ms, std::int64_t forget_before_ms) override {
    guarded("retire_tool_keys", [&] {
      auto db = writer_.lock();
      Transaction tx(*db);
      db->run("UPDATE lti_tool_keys SET retired_at_ms = ? WHERE created_at_ms < ? AND retired_at_ms IS NULL", now_ms,
              created_before_ms);
      db->run("DELETE FROM lti_tool_keys WHERE retired_at_ms IS NOT NULL AND retired_at_ms < ?", forget_before_ms);
      tx.commit();
    });
  }

  void save_launch_state(const LtiLaunchState& s) override {
    guarded("save_launch_state", [&] {
      writer_.lock()->run(
          "INSERT INTO lti_launch_states (state_hash, browser_hash, nonce, platform_id, target_link_uri, created_at_ms, "
          "expires_at_ms) VALUES (?, ?, ?, ?, ?, ?, ?)",
          s.state_hash, s.browser_hash, s.nonce, s.platform_id, s.target_link_uri, s.created_at_ms, s.expires_at_ms);
    });
  }

  std::optional<LtiLaunchState> take_launch_state(const std::string& state_hash) override {
    return guarded("take_launch_state", [&] {
      auto db = writer_.lock();
      Transaction tx(*db);
      auto s = db->first(
          "SELECT state_hash, browser_hash, nonce, platform_id, target_link_uri, created_at_ms, expires_at_ms "
          "FROM lti_launch_states WHERE state_hash = ?",
          state_hash, [](const Row& r) {
            return LtiLaunchState{r.text(0), r.text(1), r.text(2), r.int64(3), r.text(4), r.int64(5), r.int64(6)};
          });
      if (s) db->run("DELETE FROM lti_launch_states WHERE state_hash = ?", state_hash);
      tx.commit();
      return s;
    });
  }

  int purge_launch_states(std::int64_t now_ms) override {
    return guarded("purge_launch_states", [&] {
      return static_cast<int>(writer_.lock()->run("DELETE FROM lti_launch_states WHERE expires_at_ms <= ?", now_ms));
    });
  }

  void trim_launch_states(std::int64_t keep) override {
    guarded("trim_launch_states", [&] {
      auto db = writer_.lock();
      const auto n = db->row<std::int64_t>("SELECT count(*) FROM lti_launch_states");
      if (n > keep)
        db->run("DELETE FROM lti_launch_states WHERE state_hash IN "
                "(SELECT state_hash FROM lti_launch_states ORDER BY created_at_ms LIMIT ?)",
                n - keep);
    });
  }

  std::int64_t count_launch_states() override {
    return guarded("count_launch_states",
                   [&] { return reader_.lock()->row<std::int64_t>("SELECT count(*) FROM lti_launch_states"); });
  }

  std::optional<std::int64_t> find_lti_user(const std::string& issuer, const std::string& subject) override {
    return guarded("find_lti_user", [&] {
      return reader_.lock()->one<std::int64_t>("SELECT user_id FROM lti_users WHERE issuer = ? AND subject = ?", issuer,
                                               subject);
    });
  }

  std::int64_t create_lti_user(const std::string& issuer, const std::string& subject, const std::string& username,
                               const std::string& name, const std::string& email, std::int64_t now_ms) override {
    return guarded("create_lti_user", [&] {
      auto db = writer_.lock();
      Transaction tx(*db);
      // No password: "!lti" is no argon2id string, so no password ever verifies against it.
      const std::int64_t id = db->insert(
          "INSERT INTO users (username, role, password_hash, created_at_ms) VALUES (?, 'student', '!lti', ?)", username,
          now_ms);
      db->run("INSERT INTO lti_users (issuer, subject, user_id, name, email) VALUES (?, ?, ?, ?, ?)", issuer, subject, id,
              name, email);
      tx.commit();
      return id;
    });
  }

  void update_lti_user(const std::string& issuer, const std::string& subject, const std::string& name,
                       const std::string& email) override {
    guarded("update_lti_user", [&] {
      writer_.lock()->run("UPDATE lti_users SET name = ?, email = ? WHERE issuer = ? AND subject = ?", name, email, issuer,
                          subject);
    });
  }

  std::optional<std::string> line_item(std::int64_t assignment_id, std::int64_t platform_id) override {
    return guarded("line_item", [&] {
      return reader_.lock()->one<std::string>(
          "SELECT lineitem_url FROM lti_line_items WHERE assignment_id = ? AND platform_id = ?", assignment_id, platform_id);
    });
  }

  void save_line_item(std::int64_t assignment_id, std::int64_t platform_id, const std::string& url) override {
    guarded("save_line_item", [&] {
      writer_.lock()->run("INSERT INTO lti_line_items (assignment_id, platform_id, lineitem_url) VALUES (?, ?, ?) "
                          "ON CONFLICT (assignment_id, platform_id) DO UPDATE SET lineitem_url = excluded.lineitem_url",
                          assignment_id, platform_id, url);
    });
  }

  std::int64_t enqueue_score(const OutboxScore& o) override {
    return guarded("enqueue_score", [&] {
      return writer_.lock()->insert(
          "INSERT INTO lti_score_outbox (assignment_id, student_id, score, next_attempt_at_ms, created_at_ms) "
          "VALUES (?, ?, ?, ?, ?)",
          o.assignment_id, o.student_id, o.score.dump(), o.next_attempt_at_ms, o.created_at_ms);
    });
  }

  std::vector<OutboxScore> due_scores(std::int64_t now_ms, int limit) override {
    return guarded("due_scores", [&] {
      return reader_.lock()->all(std::string(outbox_select) +
                                     "WHERE o.state = 'pending' AND o.next_attempt_at_ms <= ? AND NOT EXISTS "
                                     "(SELECT 1 FROM lti_score_outbox p WHERE p.state = 'pending' AND "
                                     "p.assignment_id = o.assignment_id AND p.student_id = o.student_id AND p.id < o.id) "
                                     "ORDER BY o.id LIMIT ?",
                                 now_ms, limit, read_outbox);
    });
  }

  std::optional<std::int64_t> next_score_due_ms() override {
    return guarded("next_score_due_ms", [&] {
      // of the scores due_scores can give: the oldest pending one of each (assignment, student)
      return reader_.lock()->row<std::optional<std::int64_t>>(
          "SELECT min(o.next_attempt_at_ms) FROM lti_score_outbox o WHERE o.state = 'pending' AND NOT EXISTS "
          "(SELECT 1 FROM lti_score_outbox p WHERE p.state = 'pending' AND p.assignment_id = o.assignment_id AND "
          "p.student_id = o.student_id AND p.id < o.id)");
    });
  }

  void score_sent(std::int64_t id, std::int64_t now_ms) override {
    guarded("score_sent", [&] {
      writer_.lock()->run(
          "UPDATE lti_score_outbox SET state = 'sent', sent_at_ms = ?, attempts = attempts + 1, last_error = NULL "
          "WHERE id = ?",
          now_ms, id);
    });
  }

  void score_deferred(std::int64_t id, int attempts, std::int64_t next_at, const std::string& error) override {
    guarded("score_deferred", [&] {
      writer_.lock()->run("UPDATE lti_score_outbox SET attempts = ?, next_attempt_at_ms = ?, last_error = ? WHERE id = ?",
                          attempts, next_at, error, id);
    });
  }

  void score_failed(std::int64_t id, int attempts, const std::string& error) override {
    guarded("score_failed", [&] {
      writer_.lock()->run("UPDATE lti_score_outbox SET state = 'failed', attempts = ?, last_error = ? WHERE id = ?", attempts,
                          error, id);
    });
  }

  std::vector<OutboxScore> scores_of(std::int64_t assignment_id) override {
    return guarded("scores_of", [&] {
      return reader_.lock()->all(std::string(outbox_select) + "WHERE o.assignment_id = ? ORDER BY o.id DESC LIMIT 5000",
                                 assignment_id, read_outbox);
    });
  }

  std::optional<std::pair<std::string, std::string>> lti_identity(std::int64_t user_id) override {
    return guarded("lti_identity", [&] {
      return reader_.lock()->first("SELECT issuer, subject FROM lti_users WHERE user_id = ?", user_id,
                                   [](const Row& r) { return std::pair{r.text(0), r.text(1)}; });
    });
  }

  void save_deep_link(const LtiDeepLink& d) override {
    guarded("save_deep_link", [&] {
      writer_.lock()->run(
          "INSERT INTO lti_deep_links (token_hash, user_id, platform_id, deployment_id, course_id, settings, created_at_ms, "
          "expires_at_ms) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
          d.token_hash, d.user_id, d.platform_id, d.deployment_id, d.course_id, d.settings.dump(), d.created_at_ms,
          d.expires_at_ms);
    });
  }

  std::optional<LtiDeepLink> find_deep_link(const std::string& token_hash, std::int64_t now_ms) override {
    return guarded("find_deep_link", [&] {
      return reader_.lock()->first(
          "SELECT token_hash, user_id, platform_id, deployment_id, course_id, settings, created_at_ms, expires_at_ms "
          "FROM lti_deep_links WHERE token_hash = ? AND expires_at_ms > ?",
          token_hash, now_ms, [](const Row& r) {
            return LtiDeepLink{r.text(0), r.int64(1), r.int64(2), r.text(3), r.int64(4),
                               nlohmann::json::parse(r.text(5), nullptr, false), r.int64(6), r.int64(7)};
          });
    });
  }

  bool take_deep_link(const std::string& token_hash) override {
    return guarded("take_deep_link", [&] {
      return writer_.lock()->run("DELETE FROM lti_deep_links WHERE token_hash = ?", token_hash) > 0;
    });
  }

  int purge_deep_links(std::int64_t now_ms) override {
    return guarded("purge_deep_links", [&] {
      return static_cast<int>(writer_.lock()->run("DELETE FROM lti_deep_links WHERE expires_at_ms <= ?", now_ms));
    });
  }

  void trim_deep_links(std::int64_t user_id, int keep) override {
    guarded("trim_deep_links", [&] {
      writer_.lock()->run(
          "DELETE FROM lti_deep_links WHERE user_id = ? AND token_hash NOT IN (SELECT token_hash FROM lti_deep_links "
          "WHERE user_id = ? ORDER BY created_at_ms DESC LIMIT ?)",
          user_id, user_id, static_cast<std::int64_t>(keep));
    });
  }

  std::optional<std::int64_t> resource_link_assignment(std::int64_t platform_id, const std::string& resource_link_id) override {
    return guarded("resource_link_assignment", [&] {
      return reader_.lock()->first(
          "SELECT assignment_id FROM lti_resource_links WHERE platform_id = ? AND resource_link_id = ?",
          platform_id, resource_link_id, [](const Row& r) { return r.int64(0); });
    });
  }

  void save_resource_link(std::int64_t platform_id, const std::string& resource_link_id, std::int64_t assignment_id) override {
    guarded("save_resource_link", [&] {
      writer_.lock()->run(
          "INSERT INTO lti_resource_links (platform_id, resource_link_id, assignment_id) VALUES (?, ?, ?) "
          "ON CONFLICT (platform_id, resource_link_id) DO UPDATE SET assignment_id = excluded.assignment_id",
          platform_id, resource_link_id, assignment_id);
    });
  }

  std::optional<std::string> lti_name(std::int64_t user_id) override {
    return guarded("lti_name", [&] {
      auto n = reader_.lock()->first("SELECT name FROM lti_users WHERE user_id = ?", user_id,
                                     [](const Row& r) { return r.text(0); });
      return n && !n->empty() ? n : std::nullopt;
    });
  }

  std::optional<LtiContext> context_of_course(std::int64_t course_id) override {
    return guarded("context_of_course", [&] {
      return reader_.lock()->first(
          "SELECT platform_id, context_id, deployment_id, course_id, title, label, memberships_url, lineitems_url "
          "FROM lti_contexts WHERE course_id = ?",
          course_id, read_context);
    });
  }

  std::optional<LtiContext> find_context(std::int64_t platform_id, const std::string& context_id) override {
    return guarded("find_context", [&] {
      return reader_.lock()->first(
          "SELECT platform_id, context_id, deployment_id, course_id, title, label, memberships_url, lineitems_url "
          "FROM lti_contexts WHERE platform_id = ? AND context_id = ?",
          platform_id, context_id, read_context);
    });
  }

  void save_context(const LtiContext& c) override {
    guarded("save_context", [&] {
      writer_.lock()->run(
          "INSERT INTO lti_contexts (platform_id, context_id, deployment_id, course_id, title, label, memberships_url, "
          "lineitems_url) VALUES (?, ?, ?, ?, ?, ?, ?, ?) "
          "ON CONFLICT (platform_id, context_id) DO UPDATE SET deployment_id = excluded.deployment_id, "
          "title = excluded.title, label = excluded.label, "
          "memberships_url = coalesce(excluded.memberships_url, lti_contexts.memberships_url), "
          "lineitems_url = coalesce(excluded.lineitems_url, lti_contexts.lineitems_url)",
          c.platform_id, c.context_id, c.deployment_id, c.course_id, c.title, c.label, c.memberships_url,
          c.lineitems_url);
    });
  }

 private:
  static std::vector<std::string> deployments(Database& db, std::int64_t platform_id) {
    return db.all("SELECT deployment_id FROM lti_deployments WHERE platform_id = ? ORDER BY deployment_id", platform_id,
                  [](const Row& r) { return r.text(0); });
  }

  Connection& writer_;
  Connection& reader_;
};

}  // namespace

std::unique_ptr<LtiStore> make_lti_store(Connection& writer, Connection& reader) {
  return std::make_unique<SqlLtiStore>(writer, reader);
}

}  // namespace maglev::server::sql
