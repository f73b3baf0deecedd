// The SQL implementation (SQLite and PostgreSQL) of StationStore (station_store.h) on SqlStore's connections
// (migrations/0006_rig_stations.sql).
#include "maglev/server/station_store.h"

#include "sql.h"
#include "sql_store.h"

#include <algorithm>

namespace maglev::server {

std::string check_station_name(const std::string& name) {
  if (name.empty() || name.size() > 40) return "must be 1 to 40 characters";
  auto ok = [](char c) { return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-'; };
  if (!std::all_of(name.begin(), name.end(), ok)) return "may hold only a-z, 0-9 and '-'";
  if (name.front() == '-') return "must start with a letter or a digit";
  return "";
}

namespace sql {
namespace {

constexpr const char* station_select =
    "SELECT id, name, created_at_ms, revoked_at_ms, last_seen_at_ms, coalesce(last_hello, '') FROM rig_stations ";

RigStation read_station(const Row& r) {
  RigStation s;
  s.id = r.int64(0);
  s.name = r.text(1);
  s.created_at_ms = r.int64(2);
  s.revoked_at_ms = r.optional_int64(3);
  s.last_seen_at_ms = r.optional_int64(4);
  s.last_hello = r.text(5);
  return s;
}

class SqlStationStore final : public StationStore {
 public:
  SqlStationStore(Connection& writer, Connection& reader) : writer_(writer), reader_(reader) {}

  std::int64_t create_station(const std::string& name, const std::string& token_hash, std::int64_t now_ms) override {
    return guarded("create_station", [&] {
      auto db = writer_.lock();
      if (db->exists("SELECT 1 FROM rig_stations WHERE name = ?", name))
        throw StoreError("the station " + name + " is already registered");
      return db->insert("INSERT INTO rig_stations (name, token_hash, created_at_ms) VALUES (?, ?, ?)", name, token_hash,
                        now_ms);
    });
  }

  std::vector<RigStation> list_stations() override {
    return guarded("list_stations",
                   [&] { return reader_.lock()->all(std::string(station_select) + "ORDER BY name", read_station); });
  }

  std::optional<RigStation> find_station(std::int64_t id) override {
    return guarded("find_station",
                   [&] { return reader_.lock()->first(std::string(station_select) + "WHERE id = ?", id, read_station); });
  }

  std::optional<RigStation> station_of_token(const std::string& token_hash) override {
    return guarded("station_of_token", [&] {
      return reader_.lock()->first(std::string(station_select) + "WHERE token_hash = ? AND revoked_at_ms IS NULL",
                                   token_hash, read_station);
    });
  }

  bool revoke_station(std::int64_t id, std::int64_t now_ms) override {
    return guarded("revoke_station", [&] {
      return writer_.lock()->run("UPDATE rig_stations SET revoked_at_ms = ? WHERE id = ? AND revoked_at_ms IS NULL", now_ms,
                                 id) > 0;
    });
  }

  void station_seen(std::int64_t id, const std::string& hello_json, std::int64_t now_ms) override {
    guarded("station_seen", [&] {
      writer_.lock()->run("UPDATE rig_stations SET last_seen_at_ms = ?, last_hello = ? WHERE id = ?", now_ms, hello_json, id);
    });
  }

  std::string rig_queue(const std::string& rig) override {
    return guarded("rig_queue of " + rig, [&] {
      return reader_.lock()->one<std::string>("SELECT state FROM rig_queues WHERE rig = ?", rig).value_or("");
    });
  }

  std::string update_rig_queue(const std::string& rig, const std::function<std::string(const std::string&)>& change,
                               std::int64_t now_ms) override {
    return guarded("update_rig_queue of " + rig, [&] {
      auto db = writer_.lock();
      Transaction tx(*db);
      const std::string before = db->one<std::string>("SELECT state FROM rig_queues WHERE rig = ?", rig).value_or("");
      std::string after = change(before);
      if (after != before) {
        db->run("INSERT INTO rig_queues (rig, state, updated_at_ms) VALUES (?, ?, ?) "
                "ON CONFLICT (rig) DO UPDATE SET state = excluded.state, updated_at_ms = excluded.updated_at_ms",
                rig, after, now_ms);
        tx.commit();
      }
      return after;
    });
  }

 private:
  Connection& writer_;
  Connection& reader_;
};

}  // namespace

std::unique_ptr<StationStore> make_station_store(Connection& writer, Connection& reader) {
  return std::make_unique<SqlStationStore>(writer, reader);
}

}  // namespace sql
}  // namespace maglev::server
