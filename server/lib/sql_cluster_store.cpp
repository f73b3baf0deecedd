// ClusterStore (cluster_store.h) on SqlStore's connections, for SQLite and PostgreSQL
// (migrations/0007_cluster.sql): the servers' leases, the live sessions they hold, and reaping a
// server whose lease ran out. Every write is one write transaction (on PostgreSQL under the
// writers' advisory lock), so two servers never reap the same server or admit past a cap.
#include "maglev/server/cluster_store.h"

#include "sql.h"
#include "sql_store.h"

namespace maglev::server::sql {
namespace {

constexpr const char* session_select =
    "SELECT l.id, l.server_id, s.internal_url, s.lease_until_ms, l.owner_id, l.run_id, l.created_at_ms, l.ended_at_ms "
    "FROM live_sessions l JOIN lab_servers s ON s.id = l.server_id ";

LiveSessionRecord read_session(const Row& r) {
  LiveSessionRecord s;
  s.id = r.text(0);
  s.server_id = r.text(1);
  s.internal_url = r.text(2);
  s.lease_until_ms = r.int64(3);
  s.owner_id = r.int64(4);
  s.run_id = r.optional_int64(5);
  s.created_at_ms = r.int64(6);
  s.ended_at_ms = r.optional_int64(7);
  return s;
}

// The running runs of a set of servers become aborted; samples_done is what their chunks hold.
constexpr const char* abort_runs_sql =
    "UPDATE runs SET outcome = 'aborted', reason = ?, ended_at_ms = ?, samples_done = "
    "(SELECT coalesce(sum(c.sample_count), 0) FROM trace_chunks c WHERE c.run_id = runs.id) "
    "WHERE outcome = 'running' AND rig NOT LIKE '%@%' AND ";

class SqlClusterStore final : public ClusterStore {
 public:
  SqlClusterStore(Connection& writer, Connection& reader) : writer_(writer), reader_(reader) {}

  void register_server(const ServerRecord& s) override {
    guarded("register_server '" + s.id + "'", [&] {
      writer_.lock()->run(
          "INSERT INTO lab_servers (id, internal_url, software_version, started_at_ms, lease_until_ms) "
          "VALUES (?, ?, ?, ?, ?) ON CONFLICT (id) DO UPDATE SET internal_url = excluded.internal_url, "
          "software_version = excluded.software_version, lease_until_ms = excluded.lease_until_ms",
          s.id, s.internal_url, s.software_version, s.started_at_ms, s.lease_until_ms);
    });
  }

  bool renew_lease(const std::string& id, std::int64_t until_ms) override {
    return guarded("renew_lease of '" + id + "'", [&] {
      // Under the write lock, as reap_server: a renewal never lands between its check and its end.
      auto db = writer_.lock();
      Transaction tx(*db);
      const bool renewed = db->run("UPDATE lab_servers SET lease_until_ms = ? WHERE id = ?", until_ms, id) > 0;
      tx.commit();
      return renewed;
    });
  }

  void deregister_server(const std::string& id) override {
    guarded("deregister_server '" + id + "'", [&] {
      auto db = writer_.lock();
      Transaction tx(*db);
      // A job its runner abandoned at the stop goes back to the queue, for any server.
      db->run("UPDATE grading_jobs SET status = 'queued', server_id = NULL WHERE status = 'running' AND server_id = ?", id);
      db->run("DELETE FROM live_sessions WHERE server_id = ?", id);
      db->run("DELETE FROM station_links WHERE server_id = ?", id);
      db->run("DELETE FROM server_rigs WHERE server_id = ?", id);
      db->run("DELETE FROM lab_servers WHERE id = ?", id);
      tx.commit();
    });
  }

  std::vector<ServerRecord> servers() override {
    return guarded("servers", [&] {
      return reader_.lock()->all(
          "SELECT id, internal_url, software_version, started_at_ms, lease_until_ms FROM lab_servers ORDER BY id",
          [](const Row& r) { return ServerRecord{r.text(0), r.text(1), r.text(2), r.int64(3), r.int64(4)}; });
    });
  }

  std::vector<std::string> expired_servers(std::int64_t now_ms) override {
    return guarded("expired_servers", [&] {
      return reader_.lock()->all("SELECT id FROM lab_servers WHERE lease_until_ms <= ? ORDER BY id", now_ms,
                                 [](const Row& r) { return r.text(0); });
    });
  }

  ReapResult reap_server(const std::string& id, const std::string& reason, std::int64_t now_ms) override {
    return guarded("reap_server '" + id + "'", [&] {
      ReapResult out;
      auto db = writer_.lock();
      Transaction tx(*db);
      // Seen again under the write lock: reaped by another server meanwhile, or renewed.
      if (!db->exists("SELECT 1 FROM lab_servers WHERE id = ? AND lease_until_ms <= ?", id, now_ms)) return out;
      out.runs_aborted = db->run(std::string(abort_runs_sql) + "server_id = ?", reason, now_ms, id);
      out.jobs_requeued =
          db->run("UPDATE grading_jobs SET status = 'queued', server_id = NULL WHERE status = 'running' AND server_id = ?", id);
      out.sessions = static_cast<int>(db->row<std::int64_t>("SELECT count(*) FROM live_sessions WHERE server_id = ?", id));
      db->run("DELETE FROM live_sessions WHERE server_id = ?", id);
      db->run("DELETE FROM station_links WHERE server_id = ?", id);
      db->run("DELETE FROM server_rigs WHERE server_id = ?", id);
      db->run("DELETE FROM lab_servers WHERE id = ?", id);
      tx.commit();
      return out;
    });
  }

  int abort_orphaned_runs(const std::string& reason, std::int64_t now_ms) override {
    return guarded("abort_orphaned_runs", [&] {
      return writer_.lock()->run(std::string(abort_runs_sql) +
                                     "(server_id IS NULL OR server_id NOT IN (SELECT id FROM lab_servers))",
                                 reason, now_ms);
    });
  }

  std::optional<std::int64_t> add_live_session(const std::string& session_id, const std::string& server_id,
                                               std::int64_t owner_id, std::int64_t max_per_user,
                                               std::int64_t now_ms) override {
    return guarded("add_live_session for user " + std::to_string(owner_id), [&]() -> std::optional<std::int64_t> {
      auto db = writer_.lock();
      Transaction tx(*db);
      const auto held = db->row<std::int64_t>(
          "SELECT count(*) FROM live_sessions l JOIN lab_servers s ON s.id = l.server_id "
          "WHERE l.owner_id = ? AND l.ended_at_ms IS NULL AND s.lease_until_ms > ?",
          owner_id, now_ms);
      if (held >= max_per_user) return held;
      db->run("INSERT INTO live_sessions (id, server_id, owner_id, created_at_ms) VALUES (?, ?, ?, ?)", session_id,
              server_id, owner_id, now_ms);
      tx.commit();
      return std::nullopt;
    });
  }

  void set_live_session_run(const std::string& session_id, std::int64_t run_id) override {
    guarded("set_live_session_run", [&] {
      writer_.lock()->run("UPDATE live_sessions SET run_id = ? WHERE id = ?", run_id, session_id);
    });
  }

  void end_live_session(const std::string& session_id, std::int64_t now_ms) override {
    guarded("end_live_session", [&] {
      writer_.lock()->run("UPDATE live_sessions SET ended_at_ms = ? WHERE id = ? AND ended_at_ms IS NULL", now_ms,
                          session_id);
    });
  }

  void remove_live_session(const std::string& session_id) override {
    guarded("remove_live_session", [&] { writer_.lock()->run("DELETE FROM live_sessions WHERE id = ?", session_id); });
  }

  std::optional<LiveSessionRecord> find_live_session(const std::string& session_id) override {
    return guarded("find_live_session", [&] {
      return reader_.lock()->first(std::string(session_select) + "WHERE l.id = ?", session_id, read_session);
    });
  }

  std::vector<LiveSessionRecord> live_sessions(std::optional<std::int64_t> owner_id, std::int64_t now_ms) override {
    return guarded("live_sessions", [&] {
      auto db = reader_.lock();
      if (owner_id)
        return db->all(std::string(session_select) + "WHERE l.owner_id = ? AND l.ended_at_ms IS NULL AND s.lease_until_ms > ? "
                       "ORDER BY l.created_at_ms",
                       *owner_id, now_ms, read_session);
      return db->all(std::string(session_select) + "WHERE l.ended_at_ms IS NULL AND s.lease_until_ms > ? ORDER BY l.created_at_ms", now_ms,
                     read_session);
    });
  }

  std::optional<std::string> claim_station_link(std::int64_t station_id, const std::string& server_id,
                                                std::int64_t now_ms) override {
    return guarded("claim_station_link of station " + std::to_string(station_id), [&]() -> std::optional<std::string> {
      auto db = writer_.lock();
      Transaction tx(*db);
      if (auto holder = db->one<std::string>(
              "SELECT l.server_id FROM station_links l JOIN lab_servers s ON s.id = l.server_id "
              "WHERE l.station_id = ? AND l.server_id <> ? AND s.lease_until_ms > ?",
              station_id, server_id, now_ms))
        return holder;
      db->run("INSERT INTO station_links (station_id, server_id, since_ms) VALUES (?, ?, ?) "
              "ON CONFLICT (station_id) DO UPDATE SET server_id = excluded.server_id, since_ms = excluded.since_ms",
              station_id, server_id, now_ms);
      tx.commit();
      return std::nullopt;
    });
  }

  void release_station_link(std::int64_t station_id, const std::string& server_id) override {
    guarded("release_station_link of station " + std::to_string(station_id), [&] {
      writer_.lock()->run("DELETE FROM station_links WHERE station_id = ? AND server_id = ?", station_id, server_id);
    });
  }

  std::optional<ServerRecord> station_link_holder(const std::string& station_name, std::int64_t now_ms) override {
    return guarded("station_link_holder", [&] {
      return reader_.lock()->first(
          "SELECT s.id, s.internal_url, s.software_version, s.started_at_ms, s.lease_until_ms FROM station_links l "
          "JOIN rig_stations r ON r.id = l.station_id JOIN lab_servers s ON s.id = l.server_id "
          "WHERE r.name = ? AND s.lease_until_ms > ?",
          station_name, now_ms,
          [](const Row& r) { return ServerRecord{r.text(0), r.text(1), r.text(2), r.int64(3), r.int64(4)}; });
    });
  }

  void serve_rigs(const std::string& server_id, const std::vector<std::string>& rigs) override {
    guarded("serve_rigs", [&] {
      auto db = writer_.lock();
      Transaction tx(*db);
      for (const auto& rig : rigs)
        db->run("INSERT INTO server_rigs (rig, server_id) VALUES (?, ?) "
                "ON CONFLICT (rig) DO UPDATE SET server_id = excluded.server_id",
                rig, server_id);
      tx.commit();
    });
  }

  std::optional<ServerRecord> rig_server(const std::string& rig, std::int64_t now_ms) override {
    return guarded("rig_server", [&] {
      return reader_.lock()->first(
          "SELECT s.id, s.internal_url, s.software_version, s.started_at_ms, s.lease_until_ms FROM server_rigs r "
          "JOIN lab_servers s ON s.id = r.server_id WHERE r.rig = ? AND s.lease_until_ms > ?",
          rig, now_ms, [](const Row& r) { return ServerRecord{r.text(0), r.text(1), r.text(2), r.int64(3), r.int64(4)}; });
    });
  }

  std::vector<ServerRecord> servers_with_rigs(const std::string& except, std::int64_t now_ms) override {
    return guarded("servers_with_rigs", [&] {
      return reader_.lock()->all(
          "SELECT id, internal_url, software_version, started_at_ms, lease_until_ms FROM lab_servers s "
          "WHERE s.id <> ? AND s.lease_until_ms > ? AND (EXISTS (SELECT 1 FROM station_links l WHERE l.server_id = s.id) "
          "OR EXISTS (SELECT 1 FROM server_rigs r WHERE r.server_id = s.id)) ORDER BY id",
          except, now_ms, [](const Row& r) { return ServerRecord{r.text(0), r.text(1), r.text(2), r.int64(3), r.int64(4)}; });
    });
  }

  std::optional<EndedSession> ended_session(const std::string& session_id) override {
    return guarded("ended_session", [&] {
      return reader_.lock()->first(
          "SELECT id, owner_id, outcome, reason, samples_done FROM runs WHERE session_id = ? AND outcome <> 'running' "
          "ORDER BY id DESC LIMIT 1",
          session_id, [](const Row& r) { return EndedSession{r.int64(0), r.int64(1), r.text(2), r.text(3), r.int64(4)}; });
    });
  }

 private:
  Connection& writer_;
  Connection& reader_;
};

}  // namespace

std::unique_ptr<ClusterStore> make_cluster_store(Connection& writer, Connection& reader) {
  return std::make_unique<SqlClusterStore>(writer, reader);
}

}  // namespace maglev::server::sql
