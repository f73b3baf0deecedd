// Store (store.h) for users, tokens and runs on either engine: SqlStore with one write and one
// read connection, each behind its own mutex (one shared connection for SQLite's ":memory:"),
// written with the query layer of sql.h, and the two ways to open it: open_sqlite_store (WAL,
// pragmas, the online backup and the integrity check) and open_postgresql_store (libpq,
// postgres.h). The migrations are applied by sql_migrations.cpp, the courses kept by
// sql_course_store.cpp. Schema, blob layout, durability and backup: docs/storage.md; the
// PostgreSQL path: docs/scale-out.md.
#include "postgres.h"
#include "sql.h"
#include "sql_migrations.h"
#include "sql_store.h"
#include "sqlite.h"

#include <sodium.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdint>
#include <limits>
#include <thread>
#include <tuple>
#include <utility>

namespace maglev::server {

// ---------------------------------------------------------------------------------------------
// Roles

const char* to_string(Role role) {
  switch (role) {
    case Role::student: return "student";
    case Role::instructor: return "instructor";
    case Role::admin: return "admin";
  }
  return "student";
}

std::optional<Role> parse_role(std::string_view text) {
  if (text == "student") return Role::student;
  if (text == "instructor") return Role::instructor;
  if (text == "admin") return Role::admin;
  return std::nullopt;
}

// ---------------------------------------------------------------------------------------------
// Rows and SQL

namespace {

using sql::Connection;
using sql::Database;
using sql::Dialect;
using sql::Failure;
using sql::guarded;
using sql::Row;
using sql::Transaction;

// Metrics with a sort column metric_<name> in runs (migrations/0001_initial.sql).
constexpr std::array<const char*, 15> metric_names = {
    "mae_m",         "rmse_m",       "error_std_m",      "command_rms",
    "iae",           "ise",          "itae",             "overshoot_pct",
    "rise_time_s",   "settling_time_s", "steady_state_error_m", "saturation_fraction",
    "contact_events", "slip_events", "current_estimate_mae_A"};

constexpr std::array<const char*, 5> plain_sort_keys = {"started_at", "id", "preset", "outcome",
                                                         "controller_type"};

// NULL for an empty text.
std::optional<std::string> optional_text(const std::string& s) {
  if (s.empty()) return std::nullopt;
  return s;
}

bool is_final_outcome(std::string_view outcome) {
  return outcome == "completed" || outcome == "stopped" || outcome == "aborted" || outcome == "fault";
}

std::string in_quotes(std::string_view text) {
  std::string s(text.substr(0, 100));
  if (text.size() > 100) s += "...";
  return "'" + s + "'";
}

constexpr const char* summary_columns =
    "r.id, r.owner_id, u.username, r.preset, r.controller_type, r.rig, r.outcome, r.reason, "
    "r.sample_time_s, r.samples_planned, r.samples_done, r.late_ticks, r.started_at_ms, "
    "r.ended_at_ms, r.software_version, r.metrics";
constexpr int summary_column_count = 16;

RunSummary read_summary(const Row& s) {
  RunSummary r;
  r.id = s.int64(0);
  r.owner_id = s.int64(1);
  r.owner = s.text(2);
  r.preset = s.text(3);
  r.controller_type = s.text(4);
  r.rig = s.text(5);
  r.outcome = s.text(6);
  r.reason = s.text(7);
  r.sample_time_s = s.real(8);
  r.samples_planned = s.int64(9);
  r.samples_done = s.int64(10);
  r.late_ticks = s.int64(11);
  r.started_at_ms = s.int64(12);
  r.ended_at_ms = s.optional_int64(13);
  r.software_version = s.text(14);
  r.metrics = s.is_null(15) ? nlohmann::json(nullptr) : nlohmann::json::parse(s.text(15));
  return r;
}

constexpr const char* user_select = "SELECT id, username, role, password_hash, created_at_ms FROM users";

User read_user(const Row& s) {
  User u;
  u.id = s.int64(0);
  u.username = s.text(1);
  const auto role = parse_role(s.text(2));
  if (!role)
    throw StoreError("user " + std::to_string(u.id) + " has an unknown role " + in_quotes(s.text(2)));
  u.role = *role;
  u.password_hash = s.text(3);
  u.created_at_ms = s.int64(4);
  return u;
}

constexpr const char* token_select = "SELECT user_id, kind, expires_at_ms, created_at_ms, id FROM tokens";

Token read_token(const Row& s) {
  Token t;
  t.user_id = s.int64(0);
  t.kind = s.text(1);
  t.expires_at_ms = s.int64(2);
  t.created_at_ms = s.int64(3);
  t.id = s.int64(4);
  return t;
}

// first_sample, sample_count, data
TraceChunk read_chunk(const Row& s) {
  return TraceChunk{s.int64(0), s.int64(1), s.column<std::vector<unsigned char>>(2)};
}

// The UPDATE of finish_run: the outcome, then the metric_<name> sort columns.
const std::string& finish_run_sql() {
  static const std::string sql = [] {
    std::string text =
        "UPDATE runs SET outcome = ?, reason = ?, metrics = ?, samples_done = ?, "
        "late_ticks = ?, ended_at_ms = ?";
    for (const char* name : metric_names) text += std::string(", metric_") + name + " = ?";
    return text + " WHERE id = ? AND outcome = 'running'";
  }();
  return sql;
}

}  // namespace

namespace sql {

ListRunsSql list_runs_sql(const RunQuery& q, Dialect dialect) {
  // The sort key maps to a fixed column name: no text of the query reaches the SQL.
  std::string column;
  bool nullable = false;
  if (q.sort == "started_at") column = "r.started_at_ms";
  else if (q.sort == "id") column = "r.id";
  else if (q.sort == "preset") column = "r.preset";
  else if (q.sort == "outcome") column = "r.outcome";
  else if (q.sort == "controller_type") column = "r.controller_type";
  else {
    for (const char* name : metric_names) {
      if (q.sort == name) {
        column = std::string("r.metric_") + name;
        nullable = true;
      }
    }
  }
  if (column.empty()) {
    std::string accepted;
    for (const char* k : plain_sort_keys) accepted += std::string(accepted.empty() ? "" : ", ") + k;
    for (const char* k : metric_names) accepted += std::string(", ") + k;
    throw StoreError("unknown sort key " + in_quotes(q.sort) + "; accepted: " + accepted);
  }

  // The page walks the index of (owner_id,) sort key and stops after limit + offset rows: the
  // other filters are made residual with a unary + (which keeps SQLite from choosing their
  // index and then sorting every match). The count may use any index. PostgreSQL plans with
  // statistics and has no unary + on text: there the filters stay plain.
  ListRunsSql out;
  std::string where_count, where_page;
  auto add = [&](const char* sql_column, const char* op, QueryValue value) {
    const bool indexable = dialect != Dialect::sqlite || std::string_view(sql_column) == "r.owner_id" ||
                           column == sql_column;
    where_count += where_count.empty() ? " WHERE " : " AND ";
    where_page += where_page.empty() ? " WHERE " : " AND ";
    where_count += std::string(sql_column) + op;
    where_page += (indexable ? "" : "+") + std::string(sql_column) + op;
    out.parameters.push_back(std::move(value));
  };
  if (q.owner_id) add("r.owner_id", " = ?", *q.owner_id);
  if (q.preset) add("r.preset", " = ?", *q.preset);
  if (q.controller_type) add("r.controller_type", " = ?", *q.controller_type);
  if (q.outcome) add("r.outcome", " = ?", *q.outcome);
  if (q.started_after_ms) add("r.started_at_ms", " >= ?", *q.started_after_ms);
  if (q.started_before_ms) add("r.started_at_ms", " < ?", *q.started_before_ms);
  if (q.visible_to) {
    const char* clause =
        "(r.owner_id = ? OR r.owner_id IN (SELECT e.user_id FROM enrolments e WHERE e.course_id IN "
        "(SELECT c.id FROM courses c WHERE c.instructor_id = ? UNION SELECT s.course_id FROM course_staff s "
        "WHERE s.user_id = ?)))";
    for (std::string* where : {&where_count, &where_page}) *where += (where->empty() ? " WHERE " : " AND ") + std::string(clause);
    for (int i = 0; i < 3; ++i) out.parameters.push_back(*q.visible_to);
  }

  const char* direction = q.descending ? " DESC" : " ASC";
  std::string order = " ORDER BY " + column + direction;
  // Runs without the metric (running, or the metric is null) come last in both directions.
  if (nullable) order += " NULLS LAST";
  if (column != "r.id") order += std::string(", r.id") + direction;

  out.count = "SELECT count(*) FROM runs r" + where_count;
  out.page = std::string("SELECT ") + summary_columns +
             " FROM runs r JOIN users u ON u.id = r.owner_id" + where_page + order + " LIMIT ? OFFSET ?";
  return out;
}

}  // namespace sql

// ---------------------------------------------------------------------------------------------
// The store

namespace {

// The store's two connections, opened, set up and migrated (the same one twice for SQLite's
// ":memory:").
struct Connections {
  std::shared_ptr<Connection> writer, reader;
};

constexpr int busy_timeout_ms = 5000;
// 16 MiB of page cache per SQLite connection (the default is 2 MiB): the runs table has an
// index per sort key, and index pages that stay cached keep inserts and sorted walks cheap.
constexpr const char* cache_size_pragma = "PRAGMA cache_size = -16384";

Connections open_sqlite(const std::string& name, const std::vector<sql::Migration>& migrations) {
  const bool memory = name == ":memory:";
  Connections c;
  auto w = std::make_unique<sqlite::Database>(name, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX);
  sqlite3_busy_timeout(w->get(), busy_timeout_ms);
  w->exec("PRAGMA foreign_keys = ON", "enabling foreign keys");
  // Refuse a newer database before changing anything in it (journal mode included).
  sql::check_version(*w, migrations);
  if (!memory) {
    auto s = w->prepare("PRAGMA journal_mode = WAL");
    const std::string mode = s.step() ? s.text(0) : std::string("unknown");
    if (mode != "wal") throw StoreError("cannot switch to WAL mode (the journal mode stays " + in_quotes(mode) + ")");
  }
  w->exec("PRAGMA synchronous = NORMAL", "setting synchronous = NORMAL");
  w->exec(cache_size_pragma, "setting the page cache size");
  sql::migrate(*w, migrations);
  c.writer = std::make_shared<Connection>(std::move(w));
  if (memory) {
    c.reader = c.writer;  // a ":memory:" database exists in one connection only
    return c;
  }
  auto r = std::make_unique<sqlite::Database>(name, SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX);
  sqlite3_busy_timeout(r->get(), busy_timeout_ms);
  r->exec("PRAGMA query_only = ON", "making the read connection read-only");
  r->exec(cache_size_pragma, "setting the page cache size");
  c.reader = std::make_shared<Connection>(std::move(r));
  return c;
}

Connections open_postgresql(const std::string& url, const std::vector<sql::Migration>& migrations) {
  Connections c;
  auto w = std::make_unique<postgres::Database>(url);
  sql::migrate(*w, migrations);
  c.writer = std::make_shared<Connection>(std::move(w));
  auto r = std::make_unique<postgres::Database>(url, true);
  c.reader = std::make_shared<Connection>(std::move(r));
  return c;
}

class SqlStore final : public Store {
 public:
  SqlStore(Connections connections, Dialect dialect)
      : writer_(std::move(connections.writer)), reader_(std::move(connections.reader)), dialect_(dialect) {
    courses_ = sql::make_course_store(*writer_, *reader_);
    lti_ = sql::make_lti_store(*writer_, *reader_);
    stations_ = sql::make_station_store(*writer_, *reader_);
    cluster_ = sql::make_cluster_store(*writer_, *reader_);
  }

  CourseStore& courses() override { return *courses_; }
  LtiStore& lti() override { return *lti_; }
  StationStore& stations() override { return *stations_; }
  ClusterStore& cluster() override { return *cluster_; }

  // -- users ----------------------------------------------------------------------------------

  std::int64_t create_user(const std::string& username, Role role, const std::string& password_hash,
                           std::int64_t now_ms) override {
    return guarded("create_user " + in_quotes(username), [&] {
      if (username.empty()) throw StoreError("the username is empty");
      auto db = writer_->lock();
      try {
        return db->insert("INSERT INTO users (username, role, password_hash, created_at_ms) VALUES (?, ?, ?, ?)",
                          username, to_string(role), password_hash, now_ms);
      } catch (const sql::Error& e) {
        if (e.failure() == Failure::unique) throw StoreError("a user of that name already exists");
        throw;
      }
    });
  }

  std::optional<User> find_user(const std::string& username) override {
    return guarded("find_user " + in_quotes(username), [&] {
      return reader_->lock()->first(std::string(user_select) + " WHERE username = ?", username, read_user);
    });
  }

  std::optional<User> find_user(std::int64_t id) override {
    return guarded("find_user " + std::to_string(id), [&] {
      return reader_->lock()->first(std::string(user_select) + " WHERE id = ?", id, read_user);
    });
  }

  void set_password_hash(std::int64_t user_id, const std::string& password_hash) override {
    guarded("set_password_hash of user " + std::to_string(user_id), [&] {
      auto db = writer_->lock();
      Transaction tx(*db);
      if (db->run("UPDATE users SET password_hash = ? WHERE id = ?", password_hash, user_id) == 0)
        throw StoreError("no such user");
      db->run("DELETE FROM tokens WHERE user_id = ?", user_id);
      tx.commit();
    });
  }

  std::vector<User> list_users() override {
    return guarded("list_users", [&] { return reader_->lock()->all(std::string(user_select) + " ORDER BY id", read_user); });
  }

  std::int64_t count_users() override {
    return guarded("count_users", [&] { return reader_->lock()->row<std::int64_t>("SELECT count(*) FROM users"); });
  }

  // -- tokens ---------------------------------------------------------------------------------

  std::int64_t create_token(const std::string& token_hash, const Token& token) override {
    return guarded("create_token for user " + std::to_string(token.user_id), [&] {
      if (token_hash.empty()) throw StoreError("the token hash is empty");
      auto db = writer_->lock();
      try {
        return db->insert(
            "INSERT INTO tokens (hash, user_id, kind, created_at_ms, expires_at_ms) VALUES (?, ?, ?, ?, ?)",
            token_hash, token.user_id, token.kind, token.created_at_ms, token.expires_at_ms);
      } catch (const sql::Error& e) {
        if (e.failure() == Failure::unique) throw StoreError("a token with that hash exists");
        if (e.failure() == Failure::foreign_key) throw StoreError("no such user");
        throw;
      }
    });
  }

  std::optional<Token> find_token(const std::string& token_hash, std::int64_t now_ms) override {
    return guarded("find_token", [&] {
      return reader_->lock()->first(std::string(token_select) + " WHERE hash = ? AND expires_at_ms > ?", token_hash, now_ms,
                                    read_token);
    });
  }

  std::vector<Token> list_tokens(std::int64_t user_id, std::int64_t now_ms) override {
    return guarded("list_tokens of user " + std::to_string(user_id), [&] {
      return reader_->lock()->all(std::string(token_select) + " WHERE user_id = ? AND expires_at_ms > ? ORDER BY id DESC",
                                  user_id, now_ms, read_token);
    });
  }

  bool delete_user_token(std::int64_t user_id, std::int64_t token_id) override {
    return guarded("delete_user_token " + std::to_string(token_id), [&] {
      return writer_->lock()->run("DELETE FROM tokens WHERE id = ? AND user_id = ?", token_id, user_id) > 0;
    });
  }

  int delete_user_tokens(std::int64_t user_id) override {
    return guarded("delete_user_tokens of user " + std::to_string(user_id), [&] {
      return writer_->lock()->run("DELETE FROM tokens WHERE user_id = ?", user_id);
    });
  }

  std::int64_t count_tokens(std::int64_t user_id, const std::string& kind, std::int64_t now_ms) override {
    return guarded("count_tokens of user " + std::to_string(user_id), [&] {
      return reader_->lock()->row<std::int64_t>(
          "SELECT count(*) FROM tokens WHERE user_id = ? AND kind = ? AND expires_at_ms > ?", user_id, kind, now_ms);
    });
  }

  int trim_tokens(std::int64_t user_id, const std::string& kind, std::int64_t keep, std::int64_t now_ms) override {
    return guarded("trim_tokens of user " + std::to_string(user_id), [&] {
      return writer_->lock()->run(
          "DELETE FROM tokens WHERE user_id = ?1 AND kind = ?2 AND expires_at_ms > ?3 AND id NOT IN "
          "(SELECT id FROM tokens WHERE user_id = ?1 AND kind = ?2 AND expires_at_ms > ?3 ORDER BY id DESC LIMIT ?4)",
          user_id, kind, now_ms, std::max<std::int64_t>(0, keep));
    });
  }

  void delete_token(const std::string& token_hash) override {
    guarded("delete_token", [&] { writer_->lock()->run("DELETE FROM tokens WHERE hash = ?", token_hash); });
  }

  void write_batch(std::span<const WriteJob> jobs,
                   const std::function<void(size_t, const std::exception&)>& on_error) override {
    if (jobs.empty()) return;
    auto db = writer_->lock();
    std::vector<std::pair<size_t, StoreError>> errors;
    bool committed = false;
    try {
      Transaction tx(*db);
      size_t i = 0;
      for (; i < jobs.size(); ++i) {
        sql::Savepoint job(*db, "job");
        try {
          jobs[i](*this);
          job.release();
        } catch (const std::exception& e) {
          if (!db->in_transaction()) break;   // the whole transaction is gone
          job.rollback();
          errors.emplace_back(i, StoreError(e.what()));
        }
      }
      if (i == jobs.size()) {
        tx.commit();
        committed = true;
      }
    } catch (const std::exception&) {
      // BEGIN, a savepoint or COMMIT failed: nothing of the batch stands; run it job by job
    }
    if (committed) {
      for (const auto& [i, e] : errors) on_error(i, e);
      return;
    }
    for (size_t i = 0; i < jobs.size(); ++i) {
      try {
        jobs[i](*this);
      } catch (const std::exception& e) {
        on_error(i, e);
      }
    }
  }

  int purge_expired_tokens(std::int64_t now_ms) override {
    return guarded("purge_expired_tokens", [&] {
      return writer_->lock()->run("DELETE FROM tokens WHERE expires_at_ms <= ?", now_ms);
    });
  }

  // -- runs -----------------------------------------------------------------------------------

  std::int64_t create_run(const RunStart& start) override {
    return guarded("create_run for user " + std::to_string(start.owner_id), [&] {
      if (start.columns.empty()) throw StoreError("a run needs at least one trace column");
      const std::string document = start.document.dump();
      const std::string columns = nlohmann::json(start.columns).dump();
      auto db = writer_->lock();
      try {
        return db->insert(
            "INSERT INTO runs (owner_id, document, preset, controller_type, rig, sample_time_s, "
            "samples_planned, columns, column_count, started_at_ms, software_version, stored_bytes, server_id, "
            "session_id) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            start.owner_id, document, start.preset, start.controller_type, start.rig, start.sample_time_s,
            start.samples_planned, columns, static_cast<std::int64_t>(start.columns.size()), start.started_at_ms,
            start.software_version, static_cast<std::int64_t>(document.size()), optional_text(start.server_id),
            optional_text(start.session_id));
      } catch (const sql::Error& e) {
        if (e.failure() == Failure::foreign_key) throw StoreError("no such user");
        throw;
      }
    });
  }

  void append_trace_chunk(std::int64_t run_id, const TraceChunk& chunk) override {
    guarded("append_trace_chunk to run " + std::to_string(run_id), [&] {
      if (chunk.sample_count <= 0) throw StoreError("a chunk needs at least one sample");
      auto db = writer_->lock();
      Transaction tx(*db);
      const std::int64_t column_count = running_run_columns(*db, run_id);
      if (chunk.sample_count > std::numeric_limits<std::int64_t>::max() / 8 / column_count ||
          static_cast<std::uint64_t>(chunk.data.size()) !=
              static_cast<std::uint64_t>(chunk.sample_count * column_count * 8)) {
        throw StoreError("the chunk has " + std::to_string(chunk.data.size()) + " bytes, not " +
                         std::to_string(chunk.sample_count) + " samples x " +
                         std::to_string(column_count) + " columns x 8");
      }
      std::int64_t index = 0, next_sample = 0;
      if (const auto last = db->one<std::int64_t, std::int64_t>(
              "SELECT chunk_index, first_sample + sample_count FROM trace_chunks WHERE run_id = ? "
              "ORDER BY chunk_index DESC LIMIT 1",
              run_id)) {
        index = std::get<0>(*last) + 1;
        next_sample = std::get<1>(*last);
      }
      if (chunk.first_sample != next_sample) {
        throw StoreError("chunk " + std::to_string(index) + " starts at sample " +
                         std::to_string(chunk.first_sample) + "; the stored trace ends at " +
                         std::to_string(next_sample));
      }
      db->run("INSERT INTO trace_chunks (run_id, chunk_index, first_sample, sample_count, data) "
              "VALUES (?, ?, ?, ?, ?)",
              run_id, index, chunk.first_sample, chunk.sample_count, sql::Blob(chunk.data));
      db->run("UPDATE runs SET stored_bytes = stored_bytes + ? WHERE id = ?",
              static_cast<std::int64_t>(chunk.data.size()), run_id);
      tx.commit();
    });
  }

  void add_change(std::int64_t run_id, const RunChange& change) override {
    guarded("add_change to run " + std::to_string(run_id), [&] {
      const std::string text = change.change.dump();
      auto db = writer_->lock();
      if (db->run("INSERT INTO run_changes (run_id, sample, at_ms, change) "
                  "SELECT id, ?, ?, ? FROM runs WHERE id = ? AND outcome = 'running'",
                  change.sample, change.at_ms, text, run_id) == 0)
        throw_not_running(*db, run_id);
    });
  }

  void update_progress(std::int64_t run_id, std::int64_t samples_done, std::int64_t late_ticks) override {
    guarded("update_progress of run " + std::to_string(run_id), [&] {
      auto db = writer_->lock();
      if (db->run("UPDATE runs SET samples_done = ?, late_ticks = ? WHERE id = ? AND outcome = 'running'",
                  samples_done, late_ticks, run_id) == 0)
        throw_not_running(*db, run_id);
    });
  }

  void finish_run(std::int64_t run_id, const RunFinish& finish) override {
    guarded("finish_run " + std::to_string(run_id), [&] {
      if (!is_final_outcome(finish.outcome)) {
        throw StoreError("outcome " + in_quotes(finish.outcome) +
                         " is not one of completed, stopped, aborted, fault");
      }
      std::optional<std::string> metrics_text;
      if (!finish.metrics.is_null()) metrics_text = finish.metrics.dump();
      std::array<std::optional<double>, metric_names.size()> metric_values;
      if (finish.metrics.is_object()) {
        for (std::size_t i = 0; i < metric_names.size(); ++i) {
          const auto it = finish.metrics.find(metric_names[i]);
          if (it != finish.metrics.end() && it->is_number()) metric_values[i] = it->get<double>();
        }
      }
      auto db = writer_->lock();
      if (db->run(finish_run_sql(), finish.outcome, finish.reason, metrics_text, finish.samples_done,
                  finish.late_ticks, finish.ended_at_ms, sql::spread(metric_values), run_id) == 0)
        throw_not_running(*db, run_id);
    });
  }

  int abort_running_runs(const std::string& reason, std::int64_t now_ms) override {
    return guarded("abort_running_runs", [&] {
      return writer_->lock()->run(
          "UPDATE runs SET outcome = 'aborted', reason = ?, ended_at_ms = ?, samples_done = "
          "(SELECT coalesce(sum(c.sample_count), 0) FROM trace_chunks c WHERE c.run_id = runs.id) "
          // a rig station's run (its rig is rig@station) is ended by the station's upload
          "WHERE outcome = 'running' AND rig NOT LIKE '%@%'",
          reason, now_ms);
    });
  }

  RunPage list_runs(const RunQuery& query) override {
    return guarded("list_runs", [&] {
      if (query.limit < 1 || query.limit > 1000)
        throw StoreError("limit " + std::to_string(query.limit) + " is not in 1..1000");
      if (query.offset < 0) throw StoreError("offset " + std::to_string(query.offset) + " is negative");
      const sql::ListRunsSql sql = sql::list_runs_sql(query, dialect_);
      auto db = reader_->lock();
      Transaction tx(*db, Transaction::Kind::deferred);  // count and page from one snapshot
      RunPage page;
      // Text built per query: prepared afresh rather than cached.
      page.total = db->prepare(sql.count).bind_all(sql::spread(sql.parameters)).row<std::int64_t>();
      page.runs = db->prepare(sql.page)
                      .bind_all(sql::spread(sql.parameters), query.limit, query.offset)
                      .all(read_summary);
      tx.commit();
      return page;
    });
  }

  std::optional<RunDetail> get_run(std::int64_t run_id) override {
    return guarded("get_run " + std::to_string(run_id), [&]() -> std::optional<RunDetail> {
      auto db = reader_->lock();
      Transaction tx(*db, Transaction::Kind::deferred);
      auto detail = db->first(std::string("SELECT ") + summary_columns +
                                  ", r.document, r.columns FROM runs r JOIN users u ON u.id = r.owner_id "
                                  "WHERE r.id = ?",
                              run_id, [](const Row& s) {
                                RunDetail d;
                                d.summary = read_summary(s);
                                d.document = nlohmann::json::parse(s.text(summary_column_count));
                                d.columns = nlohmann::json::parse(s.text(summary_column_count + 1))
                                                .get<std::vector<std::string>>();
                                return d;
                              });
      if (!detail) return std::nullopt;
      detail->changes = db->all("SELECT sample, at_ms, change FROM run_changes WHERE run_id = ? ORDER BY sample, id",
                                run_id, [](const Row& s) {
                                  return RunChange{s.int64(0), s.int64(1), nlohmann::json::parse(s.text(2))};
                                });
      tx.commit();
      return detail;
    });
  }

  std::vector<TraceChunk> trace_chunks(std::int64_t run_id) override {
    return guarded("trace_chunks of run " + std::to_string(run_id), [&] {
      return reader_->lock()->all(
          "SELECT first_sample, sample_count, data FROM trace_chunks WHERE run_id = ? ORDER BY chunk_index", run_id,
          read_chunk);
    });
  }

  std::optional<TraceChunk> trace_chunk(std::int64_t run_id, std::int64_t chunk_index) override {
    return guarded("trace chunk " + std::to_string(chunk_index) + " of run " + std::to_string(run_id), [&] {
      return reader_->lock()->first(
          "SELECT first_sample, sample_count, data FROM trace_chunks WHERE run_id = ? AND chunk_index = ?", run_id,
          chunk_index, read_chunk);
    });
  }

  TraceExtent trace_extent(std::int64_t run_id) override {
    return guarded("trace extent of run " + std::to_string(run_id), [&] {
      const auto [chunks, rows] = reader_->lock()->row<std::int64_t, std::int64_t>(
          "SELECT count(*), coalesce(sum(sample_count), 0) FROM trace_chunks WHERE run_id = ?", run_id);
      return TraceExtent{chunks, rows};
    });
  }

  std::int64_t stored_bytes(std::int64_t owner_id) override {
    return guarded("stored bytes of user " + std::to_string(owner_id), [&] {
      return reader_->lock()->row<std::int64_t>("SELECT coalesce(sum(stored_bytes), 0) FROM runs WHERE owner_id = ?",
                                                owner_id);
    });
  }

  bool delete_run(std::int64_t run_id) override {
    return guarded("delete_run " + std::to_string(run_id),
                   [&] { return writer_->lock()->run("DELETE FROM runs WHERE id = ?", run_id) > 0; });
  }

  std::string server_secret(const std::string& name, std::size_t bytes) override {
    return guarded("server secret " + name, [&] {
      auto db = writer_->lock();
      Transaction tx(*db);
      std::string value = db->first("SELECT value FROM server_secrets WHERE name = ?", name, [](const Row& s) {
                              const auto b = s.blob(0);
                              return std::string(reinterpret_cast<const char*>(b.data()), b.size());
                            }).value_or(std::string());
      if (value.size() != bytes) {
        value.resize(bytes);
        randombytes_buf(value.data(), bytes);
        db->run("INSERT INTO server_secrets (name, value) VALUES (?, ?) "
                "ON CONFLICT (name) DO UPDATE SET value = excluded.value",
                name,
                sql::Blob(reinterpret_cast<const unsigned char*>(value.data()), bytes));
      }
      tx.commit();
      return value;
    });
  }

  // -- maintenance ----------------------------------------------------------------------------

  void backup_to(const std::filesystem::path& destination) override {
    guarded("backup_to '" + destination.string() + "'", [&] {
      if (dialect_ != Dialect::sqlite) throw StoreError(not_sqlite("backup", "pg_dump"));
      if (std::filesystem::exists(destination)) throw StoreError("the file exists already");
      // Written under a temporary name and renamed when complete: a backup file is never partial.
      std::filesystem::path partial = destination;
      partial += ".partial";
      std::filesystem::remove(partial);
      {
        sqlite::Database target(partial.string(), SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX);
        sqlite3_backup* backup = nullptr;
        {
          const auto source = writer_->lock();
          backup = sqlite3_backup_init(target.get(), "main", dynamic_cast<sqlite::Database&>(*source).get(), "main");
          if (backup == nullptr) sqlite::fail(target.get(), "starting the backup");
        }
        // sqlite3_backup_finish touches the source connection: under its mutex, even on errors.
        auto finish = [&] {
          const auto locked = writer_->lock();
          return sqlite3_backup_finish(std::exchange(backup, nullptr));
        };
        try {
          for (;;) {
            int rc = 0;
            {
              // Pages written by this connection meanwhile are copied into the backup as they
              // change, so releasing the lock between steps lets sessions write without
              // restarting the backup.
              const auto locked = writer_->lock();
              rc = sqlite3_backup_step(backup, backup_pages_per_step);
            }
            if (rc == SQLITE_DONE) break;
            if (rc == SQLITE_BUSY || rc == SQLITE_LOCKED) {
              std::this_thread::sleep_for(std::chrono::milliseconds(5));
            } else if (rc != SQLITE_OK) {
              throw StoreError(std::string("copying pages: ") + sqlite3_errmsg(target.get()));
            }
            std::this_thread::yield();
          }
        } catch (...) {
          finish();
          throw;
        }
        if (finish() != SQLITE_OK) sqlite::fail(target.get(), "finishing the backup");
      }
      std::filesystem::rename(partial, destination);
    });
  }

  std::string integrity_check() override {
    return guarded("integrity_check", [&] {
      if (dialect_ != Dialect::sqlite) throw StoreError(not_sqlite("the integrity check", "pg_dump and PostgreSQL's amcheck"));
      std::string out;
      reader_->lock()->each("PRAGMA integrity_check", [&](const Row& s) {
        if (!out.empty()) out += '\n';
        out += s.text(0);
      });
      return out;
    });
  }

  int schema_version() override {
    return guarded("schema_version", [&] { return reader_->lock()->schema_version(); });
  }

 private:
  static constexpr int backup_pages_per_step = 256;

  static std::string not_sqlite(const std::string& what, const std::string& instead) {
    return what + " is the SQLite store's: this store is on PostgreSQL, use " + instead +
           " (docs/scale-out.md)";
  }

  // The column count of a running run; throws when the run is absent or finished. Under the
  // write lock.
  static std::int64_t running_run_columns(Database& db, std::int64_t run_id) {
    const auto run = db.one<std::int64_t, std::string>("SELECT column_count, outcome FROM runs WHERE id = ?", run_id);
    if (!run) throw StoreError("no such run");
    const auto& [column_count, outcome] = *run;
    if (outcome != "running") throw StoreError("the run has ended (outcome " + in_quotes(outcome) + ")");
    return column_count;
  }

  [[noreturn]] static void throw_not_running(Database& db, std::int64_t run_id) {
    running_run_columns(db, run_id);
    throw StoreError("the run is not running");
  }

  std::shared_ptr<Connection> writer_;
  std::shared_ptr<Connection> reader_;
  std::unique_ptr<CourseStore> courses_;   // uses both connections: destroyed first
  std::unique_ptr<LtiStore> lti_;          // likewise
  std::unique_ptr<StationStore> stations_;  // likewise
  std::unique_ptr<ClusterStore> cluster_;   // likewise
  Dialect dialect_;
};

}  // namespace

std::unique_ptr<Store> open_sqlite_store(const std::filesystem::path& path,
                                         const std::filesystem::path& migrations_dir) {
  return guarded("opening store '" + path.string() + "'", [&]() -> std::unique_ptr<Store> {
    const auto migrations = sql::list_migrations(sql::migrations_of(migrations_dir, Dialect::sqlite));
    return std::make_unique<SqlStore>(open_sqlite(path.string(), migrations), Dialect::sqlite);
  });
}

std::unique_ptr<Store> open_postgresql_store(const std::string& url, const std::filesystem::path& migrations_dir) {
  return guarded("opening store " + postgres::redacted(url), [&]() -> std::unique_ptr<Store> {
    const auto migrations = sql::list_migrations(sql::migrations_of(migrations_dir, Dialect::postgresql));
    return std::make_unique<SqlStore>(open_postgresql(url, migrations), Dialect::postgresql);
  });
}

bool is_postgresql_url(std::string_view database) {
  return database.starts_with("postgresql://") || database.starts_with("postgres://");
}

std::string describe_database(const std::string& database) {
  return is_postgresql_url(database) ? postgres::redacted(database) : "'" + database + "'";
}

std::unique_ptr<Store> open_store(const std::string& database, const std::filesystem::path& migrations_dir) {
  if (is_postgresql_url(database)) return open_postgresql_store(database, migrations_dir);
  return open_sqlite_store(database, migrations_dir);
}

}  // namespace maglev::server
