// The SQLite implementation of Store (store.h): the RAII wrappers of sqlite.h, the migration
// runner (migrations/NNNN_title.sql, PRAGMA user_version), and SqliteStore with one write and
// one read connection, each behind its own mutex (one shared connection for ":memory:").
// Schema, blob layout, durability and backup: docs/storage.md.
#include "sqlite.h"

#include <sodium.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <fstream>
#include <limits>
#include <map>
#include <mutex>
#include <regex>
#include <sstream>
#include <chrono>
#include <system_error>
#include <thread>
#include <utility>
#include <variant>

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
// RAII wrappers

namespace sqlite {
namespace {

const sqlite3_destructor_type transient =
    reinterpret_cast<sqlite3_destructor_type>(static_cast<std::intptr_t>(-1));  // SQLITE_TRANSIENT

std::string shorten(std::string_view sql) {
  std::string s(sql.substr(0, 80));
  std::replace(s.begin(), s.end(), '\n', ' ');
  if (sql.size() > 80) s += "...";
  return s;
}

}  // namespace

void fail(sqlite3* db, std::string_view what) {
  const char* message = db != nullptr ? sqlite3_errmsg(db) : "out of memory";
  throw StoreError(std::string(what) + ": " + message);
}

Statement::Statement(sqlite3* db, std::string_view sql, bool persistent) : db_(db) {
  if (sql.size() > static_cast<std::size_t>(std::numeric_limits<int>::max()))
    throw StoreError("SQL text too long");
  const unsigned flags = persistent ? SQLITE_PREPARE_PERSISTENT : 0u;
  if (sqlite3_prepare_v3(db, sql.data(), static_cast<int>(sql.size()), flags, &stmt_, nullptr) !=
      SQLITE_OK) {
    fail(db, "preparing [" + shorten(sql) + "]");
  }
  if (stmt_ == nullptr) throw StoreError("preparing [" + shorten(sql) + "]: no statement in the text");
}

Statement::~Statement() { sqlite3_finalize(stmt_); }

Statement::Statement(Statement&& other) noexcept
    : db_(std::exchange(other.db_, nullptr)), stmt_(std::exchange(other.stmt_, nullptr)) {}

Statement& Statement::operator=(Statement&& other) noexcept {
  if (this != &other) {
    sqlite3_finalize(stmt_);
    db_ = std::exchange(other.db_, nullptr);
    stmt_ = std::exchange(other.stmt_, nullptr);
  }
  return *this;
}

void Statement::fail_here(std::string_view what) const {
  fail(db_, std::string(what) + " [" + shorten(sqlite3_sql(stmt_)) + "]");
}

Statement& Statement::bind(int index, std::int64_t value) {
  if (sqlite3_bind_int64(stmt_, index, value) != SQLITE_OK) fail_here("binding an integer");
  return *this;
}

Statement& Statement::bind(int index, double value) {
  if (sqlite3_bind_double(stmt_, index, value) != SQLITE_OK) fail_here("binding a real");
  return *this;
}

Statement& Statement::bind(int index, std::string_view text) {
  // A null pointer would bind NULL; an empty text must stay an empty text.
  const char* data = text.data() != nullptr ? text.data() : "";
  if (sqlite3_bind_text64(stmt_, index, data, static_cast<sqlite3_uint64>(text.size()), transient,
                          SQLITE_UTF8) != SQLITE_OK) {
    fail_here("binding a text");
  }
  return *this;
}

Statement& Statement::bind_blob(int index, std::span<const unsigned char> data) {
  const int rc = data.empty()
                     ? sqlite3_bind_zeroblob(stmt_, index, 0)
                     : sqlite3_bind_blob64(stmt_, index, data.data(),
                                           static_cast<sqlite3_uint64>(data.size()), transient);
  if (rc != SQLITE_OK) fail_here("binding a blob");
  return *this;
}

Statement& Statement::bind_null(int index) {
  if (sqlite3_bind_null(stmt_, index) != SQLITE_OK) fail_here("binding NULL");
  return *this;
}

Statement& Statement::bind(int index, const std::optional<double>& value) {
  return value ? bind(index, *value) : bind_null(index);
}

bool Statement::step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  fail_here("executing");
}

void Statement::run() {
  while (step()) {
  }
}

void Statement::reset() noexcept {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
}

bool Statement::is_null(int column) const { return sqlite3_column_type(stmt_, column) == SQLITE_NULL; }

std::int64_t Statement::int64(int column) const { return sqlite3_column_int64(stmt_, column); }

double Statement::real(int column) const { return sqlite3_column_double(stmt_, column); }

std::string Statement::text(int column) const {
  const auto* p = sqlite3_column_text(stmt_, column);
  const int n = sqlite3_column_bytes(stmt_, column);
  if (p == nullptr) return {};
  return std::string(reinterpret_cast<const char*>(p), static_cast<std::size_t>(n));
}

std::optional<std::int64_t> Statement::optional_int64(int column) const {
  if (is_null(column)) return std::nullopt;
  return int64(column);
}

std::span<const unsigned char> Statement::blob(int column) const {
  const void* p = sqlite3_column_blob(stmt_, column);
  const int n = sqlite3_column_bytes(stmt_, column);
  if (p == nullptr || n <= 0) return {};
  return {static_cast<const unsigned char*>(p), static_cast<std::size_t>(n)};
}

std::string Statement::sql() const { return sqlite3_sql(stmt_); }

Database::Database(const std::string& path, int flags) : path_(path) {
  const int rc = sqlite3_open_v2(path.c_str(), &db_, flags, nullptr);
  if (rc != SQLITE_OK) {
    std::string message = db_ != nullptr ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
    sqlite3_close_v2(db_);
    db_ = nullptr;
    throw StoreError("cannot open SQLite database '" + path + "': " + message);
  }
  sqlite3_extended_result_codes(db_, 1);
}

Database::~Database() {
  cache_.clear();  // finalize every cached statement before closing
  sqlite3_close_v2(db_);
}

void Database::exec(const std::string& sql, std::string_view what) {
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, nullptr) != SQLITE_OK) fail(db_, what);
}

Statement Database::prepare(std::string_view sql) { return Statement(db_, sql); }

StatementLease Database::cached(std::string_view sql) {
  auto it = cache_.find(std::string(sql));
  if (it == cache_.end())
    it = cache_.emplace(std::string(sql), std::make_unique<Statement>(db_, sql, true)).first;
  return StatementLease(*it->second);
}

std::int64_t Database::last_insert_rowid() const { return sqlite3_last_insert_rowid(db_); }

int Database::changes() const { return sqlite3_changes(db_); }

int Database::extended_errcode() const { return sqlite3_extended_errcode(db_); }

Transaction::Transaction(Database& db, Kind kind) : db_(db) {
  nested_ = sqlite3_get_autocommit(db_.get()) == 0;
  if (nested_) db_.cached("SAVEPOINT nested")->run();
  else db_.cached(kind == Kind::immediate ? "BEGIN IMMEDIATE" : "BEGIN DEFERRED")->run();
  open_ = true;
}

Transaction::~Transaction() {
  // An error may already have rolled the transaction back (SQLITE_FULL, SQLITE_IOERR, ...).
  if (!open_ || sqlite3_get_autocommit(db_.get()) != 0) return;
  if (nested_) {
    sqlite3_exec(db_.get(), "ROLLBACK TO nested", nullptr, nullptr, nullptr);
    sqlite3_exec(db_.get(), "RELEASE nested", nullptr, nullptr, nullptr);
  } else {
    sqlite3_exec(db_.get(), "ROLLBACK", nullptr, nullptr, nullptr);
  }
}

void Transaction::commit() {
  db_.cached(nested_ ? "RELEASE nested" : "COMMIT")->run();
  open_ = false;
}

}  // namespace sqlite

// ---------------------------------------------------------------------------------------------
// Migrations

namespace {

using sqlite::Database;
using sqlite::Statement;
using sqlite::Transaction;

struct Migration {
  int number = 0;
  std::filesystem::path path;
};

// Every NNNN_title.sql of the directory, by number; 1..N without gaps or duplicates.
std::vector<Migration> list_migrations(const std::filesystem::path& dir) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec))
    throw StoreError("migrations directory '" + dir.string() + "' does not exist");
  static const std::regex name_pattern(R"(^([0-9]{4})_(.+)\.sql$)");
  std::map<int, std::filesystem::path> found;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    if (!entry.is_regular_file(ec)) continue;
    const std::string name = entry.path().filename().string();
    std::smatch m;
    if (!std::regex_match(name, m, name_pattern)) continue;
    const int number = std::stoi(m[1].str());
    if (number == 0) throw StoreError("migration '" + entry.path().string() + "': numbers start at 0001");
    auto [it, inserted] = found.emplace(number, entry.path());
    if (!inserted) {
      throw StoreError("migrations '" + it->second.string() + "' and '" + entry.path().string() +
                       "' have the same number");
    }
  }
  if (ec) throw StoreError("cannot list migrations directory '" + dir.string() + "': " + ec.message());
  std::vector<Migration> out;
  int expected = 1;
  for (const auto& [number, path] : found) {
    if (number != expected) {
      throw StoreError("migrations directory '" + dir.string() + "' has no migration " +
                       std::to_string(expected) + " before '" + path.filename().string() + "'");
    }
    out.push_back({number, path});
    ++expected;
  }
  return out;
}

std::string read_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw StoreError("cannot read migration '" + path.string() + "'");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw StoreError("cannot read migration '" + path.string() + "'");
  return text.str();
}

int user_version(Database& db) {
  auto s = db.cached("PRAGMA user_version");
  if (!s->step()) throw StoreError("PRAGMA user_version returned nothing");
  return static_cast<int>(s->int64(0));
}

// Refuses a database whose schema is newer than the migrations; returns its version.
int check_version(Database& db, const std::vector<Migration>& migrations) {
  const int code_version = migrations.empty() ? 0 : migrations.back().number;
  const int version = user_version(db);
  if (version > code_version) {
    throw StoreError("database schema version " + std::to_string(version) +
                     " is newer than this maglev-lab (" + std::to_string(code_version) +
                     "); upgrade maglev-lab");
  }
  return version;
}

void migrate(Database& db, const std::vector<Migration>& migrations) {
  const int version = check_version(db, migrations);
  for (const auto& m : migrations) {
    if (m.number <= version) continue;
    const std::string script = read_file(m.path);
    Transaction tx(db, Transaction::Kind::immediate);
    // Another process may have applied it while this one waited for the write lock.
    if (user_version(db) >= m.number) continue;
    db.exec(script, "migration '" + m.path.string() + "' failed and was rolled back");
    db.exec("PRAGMA user_version = " + std::to_string(m.number),
            "setting user_version after migration '" + m.path.string() + "'");
    tx.commit();
  }
}

// ---------------------------------------------------------------------------------------------
// The store

// Metrics with a sort column metric_<name> in runs (migrations/0001_initial.sql).
constexpr std::array<const char*, 15> metric_names = {
    "mae_m",         "rmse_m",       "error_std_m",      "command_rms",
    "iae",           "ise",          "itae",             "overshoot_pct",
    "rise_time_s",   "settling_time_s", "steady_state_error_m", "saturation_fraction",
    "contact_events", "slip_events", "current_estimate_mae_A"};

constexpr std::array<const char*, 5> plain_sort_keys = {"started_at", "id", "preset", "outcome",
                                                         "controller_type"};

bool is_final_outcome(std::string_view outcome) {
  return outcome == "completed" || outcome == "stopped" || outcome == "aborted" || outcome == "fault";
}

// Runs f; a StoreError or a JSON error leaving it becomes StoreError("<what>: ...").
template <class F>
auto guarded(const std::string& what, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const StoreError& e) {
    throw StoreError(what + ": " + e.what());
  } catch (const nlohmann::json::exception& e) {
    throw StoreError(what + ": invalid JSON: " + e.what());
  } catch (const std::filesystem::filesystem_error& e) {
    throw StoreError(what + ": " + e.what());
  }
}

std::string in_quotes(std::string_view text) {
  std::string s(text.substr(0, 100));
  if (text.size() > 100) s += "...";
  return "'" + s + "'";
}

struct Connection {
  explicit Connection(const std::string& path, int flags) : db(path, flags) {}
  std::recursive_mutex mutex;   // recursive: write_batch holds it while its jobs take it again
  Database db;
};

constexpr const char* summary_columns =
    "r.id, r.owner_id, u.username, r.preset, r.controller_type, r.rig, r.outcome, r.reason, "
    "r.sample_time_s, r.samples_planned, r.samples_done, r.late_ticks, r.started_at_ms, "
    "r.ended_at_ms, r.software_version, r.metrics";
constexpr int summary_column_count = 16;

RunSummary read_summary(const Statement& s) {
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

User read_user(const Statement& s) {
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

constexpr const char* user_columns = "id, username, role, password_hash, created_at_ms";

}  // namespace

namespace sqlite {

ListRunsSql list_runs_sql(const RunQuery& q) {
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
  // index and then sorting every match). The count may use any index.
  ListRunsSql out;
  std::string where_count, where_page;
  auto add = [&](const char* sql_column, const char* op, QueryValue value) {
    const bool indexable = std::string_view(sql_column) == "r.owner_id" || column == sql_column;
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

}  // namespace sqlite

namespace {

class SqliteStore final : public Store {
 public:
  SqliteStore(const std::filesystem::path& path, const std::vector<Migration>& migrations) {
    const std::string name = path.string();
    const bool memory = name == ":memory:";
    writer_ = std::make_shared<Connection>(
        name, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX);
    Database& w = writer_->db;
    sqlite3_busy_timeout(w.get(), busy_timeout_ms);
    w.exec("PRAGMA foreign_keys = ON", "enabling foreign keys");
    // Refuse a newer database before changing anything in it (journal mode included).
    check_version(w, migrations);
    if (!memory) {
      auto s = w.prepare("PRAGMA journal_mode = WAL");
      const std::string mode = s.step() ? s.text(0) : std::string("unknown");
      if (mode != "wal")
        throw StoreError("cannot switch to WAL mode (the journal mode stays " + in_quotes(mode) + ")");
    }
    w.exec("PRAGMA synchronous = NORMAL", "setting synchronous = NORMAL");
    w.exec(cache_size_pragma, "setting the page cache size");
    migrate(w, migrations);
    if (memory) {
      reader_ = writer_;  // a ":memory:" database exists in one connection only
    } else {
      reader_ = std::make_shared<Connection>(name, SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX);
      sqlite3_busy_timeout(reader_->db.get(), busy_timeout_ms);
      reader_->db.exec("PRAGMA query_only = ON", "making the read connection read-only");
      reader_->db.exec(cache_size_pragma, "setting the page cache size");
    }
    courses_ = sqlite::make_course_store(writer_->mutex, writer_->db, reader_->mutex, reader_->db);
  }

  CourseStore& courses() override { return *courses_; }

  // -- users ----------------------------------------------------------------------------------

  std::int64_t create_user(const std::string& username, Role role, const std::string& password_hash,
                           std::int64_t now_ms) override {
    return guarded("create_user " + in_quotes(username), [&] {
      if (username.empty()) throw StoreError("the username is empty");
      std::lock_guard lock(writer_->mutex);
      Database& db = writer_->db;
      auto s = db.cached(
          "INSERT INTO users (username, role, password_hash, created_at_ms) VALUES (?, ?, ?, ?)");
      s->bind(1, username).bind(2, to_string(role)).bind(3, password_hash).bind(4, now_ms);
      try {
        s->run();
      } catch (const StoreError&) {
        if (db.extended_errcode() == SQLITE_CONSTRAINT_UNIQUE)
          throw StoreError("a user of that name already exists");
        throw;
      }
      return db.last_insert_rowid();
    });
  }

  std::optional<User> find_user(const std::string& username) override {
    return guarded("find_user " + in_quotes(username), [&]() -> std::optional<User> {
      std::lock_guard lock(reader_->mutex);
      auto s = reader_->db.cached(std::string("SELECT ") + user_columns +
                                  " FROM users WHERE username = ?");
      s->bind(1, username);
      if (!s->step()) return std::nullopt;
      return read_user(*s);
    });
  }

  std::optional<User> find_user(std::int64_t id) override {
    return guarded("find_user " + std::to_string(id), [&]() -> std::optional<User> {
      std::lock_guard lock(reader_->mutex);
      auto s = reader_->db.cached(std::string("SELECT ") + user_columns + " FROM users WHERE id = ?");
      s->bind(1, id);
      if (!s->step()) return std::nullopt;
      return read_user(*s);
    });
  }

  void set_password_hash(std::int64_t user_id, const std::string& password_hash) override {
    guarded("set_password_hash of user " + std::to_string(user_id), [&] {
      std::lock_guard lock(writer_->mutex);
      Database& db = writer_->db;
      Transaction tx(db);
      {
        auto s = db.cached("UPDATE users SET password_hash = ? WHERE id = ?");
        s->bind(1, password_hash).bind(2, user_id).run();
      }
      if (db.changes() == 0) throw StoreError("no such user");
      db.cached("DELETE FROM tokens WHERE user_id = ?")->bind(1, user_id).run();
      tx.commit();
    });
  }

  std::vector<User> list_users() override {
    return guarded("list_users", [&] {
      std::lock_guard lock(reader_->mutex);
      auto s = reader_->db.cached(std::string("SELECT ") + user_columns + " FROM users ORDER BY id");
      std::vector<User> out;
      while (s->step()) out.push_back(read_user(*s));
      return out;
    });
  }

  std::int64_t count_users() override {
    return guarded("count_users", [&] {
      std::lock_guard lock(reader_->mutex);
      auto s = reader_->db.cached("SELECT count(*) FROM users");
      s->step();
      return s->int64(0);
    });
  }

  // -- tokens ---------------------------------------------------------------------------------

  std::int64_t create_token(const std::string& token_hash, const Token& token) override {
    return guarded("create_token for user " + std::to_string(token.user_id), [&] {
      if (token_hash.empty()) throw StoreError("the token hash is empty");
      std::lock_guard lock(writer_->mutex);
      Database& db = writer_->db;
      auto s = db.cached(
          "INSERT INTO tokens (hash, user_id, kind, created_at_ms, expires_at_ms) VALUES (?, ?, ?, ?, ?)");
      s->bind(1, token_hash).bind(2, token.user_id).bind(3, token.kind).bind(4, token.created_at_ms);
      s->bind(5, token.expires_at_ms);
      try {
        s->run();
      } catch (const StoreError&) {
        const int code = db.extended_errcode();
        if (code == SQLITE_CONSTRAINT_UNIQUE) throw StoreError("a token with that hash exists");
        if (code == SQLITE_CONSTRAINT_FOREIGNKEY) throw StoreError("no such user");
        throw;
      }
      return db.last_insert_rowid();
    });
  }

  static Token read_token(Statement& s) {
    Token t;
    t.user_id = s.int64(0);
    t.kind = s.text(1);
    t.expires_at_ms = s.int64(2);
    t.created_at_ms = s.int64(3);
    t.id = s.int64(4);
    return t;
  }

  std::optional<Token> find_token(const std::string& token_hash, std::int64_t now_ms) override {
    return guarded("find_token", [&]() -> std::optional<Token> {
      std::lock_guard lock(reader_->mutex);
      auto s = reader_->db.cached(
          "SELECT user_id, kind, expires_at_ms, created_at_ms, id FROM tokens WHERE hash = ? AND expires_at_ms > ?");
      s->bind(1, token_hash).bind(2, now_ms);
      if (!s->step()) return std::nullopt;
      return read_token(*s);
    });
  }

  std::vector<Token> list_tokens(std::int64_t user_id, std::int64_t now_ms) override {
    return guarded("list_tokens of user " + std::to_string(user_id), [&] {
      std::lock_guard lock(reader_->mutex);
      auto s = reader_->db.cached(
          "SELECT user_id, kind, expires_at_ms, created_at_ms, id FROM tokens WHERE user_id = ? AND expires_at_ms > ? "
          "ORDER BY id DESC");
      s->bind(1, user_id).bind(2, now_ms);
      std::vector<Token> out;
      while (s->step()) out.push_back(read_token(*s));
      return out;
    });
  }

  bool delete_user_token(std::int64_t user_id, std::int64_t token_id) override {
    return guarded("delete_user_token " + std::to_string(token_id), [&] {
      std::lock_guard lock(writer_->mutex);
      writer_->db.cached("DELETE FROM tokens WHERE id = ? AND user_id = ?")->bind(1, token_id).bind(2, user_id).run();
      return writer_->db.changes() > 0;
    });
  }

  int delete_user_tokens(std::int64_t user_id) override {
    return guarded("delete_user_tokens of user " + std::to_string(user_id), [&] {
      std::lock_guard lock(writer_->mutex);
      writer_->db.cached("DELETE FROM tokens WHERE user_id = ?")->bind(1, user_id).run();
      return writer_->db.changes();
    });
  }

  std::int64_t count_tokens(std::int64_t user_id, const std::string& kind, std::int64_t now_ms) override {
    return guarded("count_tokens of user " + std::to_string(user_id), [&] {
      std::lock_guard lock(reader_->mutex);
      auto s = reader_->db.cached("SELECT count(*) FROM tokens WHERE user_id = ? AND kind = ? AND expires_at_ms > ?");
      s->bind(1, user_id).bind(2, kind).bind(3, now_ms);
      s->step();
      return s->int64(0);
    });
  }

  int trim_tokens(std::int64_t user_id, const std::string& kind, std::int64_t keep, std::int64_t now_ms) override {
    return guarded("trim_tokens of user " + std::to_string(user_id), [&] {
      std::lock_guard lock(writer_->mutex);
      auto s = writer_->db.cached(
          "DELETE FROM tokens WHERE id IN (SELECT id FROM tokens WHERE user_id = ? AND kind = ? AND expires_at_ms > ? "
          "ORDER BY id DESC LIMIT -1 OFFSET ?)");
      s->bind(1, user_id).bind(2, kind).bind(3, now_ms).bind(4, std::max<std::int64_t>(0, keep)).run();
      return writer_->db.changes();
    });
  }

  void delete_token(const std::string& token_hash) override {
    guarded("delete_token", [&] {
      std::lock_guard lock(writer_->mutex);
      writer_->db.cached("DELETE FROM tokens WHERE hash = ?")->bind(1, token_hash).run();
    });
  }

  void write_batch(std::span<const WriteJob> jobs,
                   const std::function<void(size_t, const std::exception&)>& on_error) override {
    if (jobs.empty()) return;
    std::lock_guard lock(writer_->mutex);
    Database& db = writer_->db;
    std::vector<std::pair<size_t, StoreError>> errors;
    bool committed = false;
    try {
      Transaction tx(db);
      size_t i = 0;
      for (; i < jobs.size(); ++i) {
        db.cached("SAVEPOINT job")->run();
        try {
          jobs[i](*this);
          db.cached("RELEASE job")->run();
        } catch (const std::exception& e) {
          if (sqlite3_get_autocommit(db.get()) != 0) break;   // the whole transaction is gone
          sqlite3_exec(db.get(), "ROLLBACK TO job", nullptr, nullptr, nullptr);
          sqlite3_exec(db.get(), "RELEASE job", nullptr, nullptr, nullptr);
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
      std::lock_guard lock(writer_->mutex);
      writer_->db.cached("DELETE FROM tokens WHERE expires_at_ms <= ?")->bind(1, now_ms).run();
      return writer_->db.changes();
    });
  }

  // -- runs -----------------------------------------------------------------------------------

  std::int64_t create_run(const RunStart& start) override {
    return guarded("create_run for user " + std::to_string(start.owner_id), [&] {
      if (start.columns.empty()) throw StoreError("a run needs at least one trace column");
      const std::string document = start.document.dump();
      const std::string columns = nlohmann::json(start.columns).dump();
      std::lock_guard lock(writer_->mutex);
      Database& db = writer_->db;
      auto s = db.cached(
          "INSERT INTO runs (owner_id, document, preset, controller_type, rig, sample_time_s, "
          "samples_planned, columns, column_count, started_at_ms, software_version, stored_bytes) "
          "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
      s->bind(1, start.owner_id)
          .bind(2, document)
          .bind(3, start.preset)
          .bind(4, start.controller_type)
          .bind(5, start.rig)
          .bind(6, start.sample_time_s)
          .bind(7, start.samples_planned)
          .bind(8, columns)
          .bind(9, static_cast<std::int64_t>(start.columns.size()))
          .bind(10, start.started_at_ms)
          .bind(11, start.software_version)
          .bind(12, static_cast<std::int64_t>(document.size()));
      try {
        s->run();
      } catch (const StoreError&) {
        if (db.extended_errcode() == SQLITE_CONSTRAINT_FOREIGNKEY) throw StoreError("no such user");
        throw;
      }
      return db.last_insert_rowid();
    });
  }

  void append_trace_chunk(std::int64_t run_id, const TraceChunk& chunk) override {
    guarded("append_trace_chunk to run " + std::to_string(run_id), [&] {
      if (chunk.sample_count <= 0) throw StoreError("a chunk needs at least one sample");
      std::lock_guard lock(writer_->mutex);
      Database& db = writer_->db;
      Transaction tx(db);
      const std::int64_t column_count = running_run_columns(db, run_id);
      if (chunk.sample_count > std::numeric_limits<std::int64_t>::max() / 8 / column_count ||
          static_cast<std::uint64_t>(chunk.data.size()) !=
              static_cast<std::uint64_t>(chunk.sample_count * column_count * 8)) {
        throw StoreError("the chunk has " + std::to_string(chunk.data.size()) + " bytes, not " +
                         std::to_string(chunk.sample_count) + " samples x " +
                         std::to_string(column_count) + " columns x 8");
      }
      std::int64_t index = 0, next_sample = 0;
      {
        auto last = db.cached(
            "SELECT chunk_index, first_sample + sample_count FROM trace_chunks WHERE run_id = ? "
            "ORDER BY chunk_index DESC LIMIT 1");
        last->bind(1, run_id);
        if (last->step()) {
          index = last->int64(0) + 1;
          next_sample = last->int64(1);
        }
      }
      if (chunk.first_sample != next_sample) {
        throw StoreError("chunk " + std::to_string(index) + " starts at sample " +
                         std::to_string(chunk.first_sample) + "; the stored trace ends at " +
                         std::to_string(next_sample));
      }
      {
        auto insert = db.cached(
            "INSERT INTO trace_chunks (run_id, chunk_index, first_sample, sample_count, data) "
            "VALUES (?, ?, ?, ?, ?)");
        insert->bind(1, run_id).bind(2, index).bind(3, chunk.first_sample).bind(4, chunk.sample_count);
        insert->bind_blob(5, chunk.data);
        insert->run();
      }
      db.cached("UPDATE runs SET stored_bytes = stored_bytes + ? WHERE id = ?")
          ->bind(1, static_cast<std::int64_t>(chunk.data.size()))
          .bind(2, run_id)
          .run();
      tx.commit();
    });
  }

  void add_change(std::int64_t run_id, const RunChange& change) override {
    guarded("add_change to run " + std::to_string(run_id), [&] {
      const std::string text = change.change.dump();
      std::lock_guard lock(writer_->mutex);
      Database& db = writer_->db;
      {
        auto s = db.cached(
            "INSERT INTO run_changes (run_id, sample, at_ms, change) "
            "SELECT id, ?, ?, ? FROM runs WHERE id = ? AND outcome = 'running'");
        s->bind(1, change.sample).bind(2, change.at_ms).bind(3, text).bind(4, run_id).run();
      }
      if (db.changes() == 0) throw_not_running(db, run_id);
    });
  }

  void update_progress(std::int64_t run_id, std::int64_t samples_done, std::int64_t late_ticks) override {
    guarded("update_progress of run " + std::to_string(run_id), [&] {
      std::lock_guard lock(writer_->mutex);
      Database& db = writer_->db;
      {
        auto s = db.cached(
            "UPDATE runs SET samples_done = ?, late_ticks = ? WHERE id = ? AND outcome = 'running'");
        s->bind(1, samples_done).bind(2, late_ticks).bind(3, run_id).run();
      }
      if (db.changes() == 0) throw_not_running(db, run_id);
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
      std::lock_guard lock(writer_->mutex);
      Database& db = writer_->db;
      {
        static const std::string sql = [] {
          std::string text =
              "UPDATE runs SET outcome = ?, reason = ?, metrics = ?, samples_done = ?, "
              "late_ticks = ?, ended_at_ms = ?";
          for (const char* name : metric_names) text += std::string(", metric_") + name + " = ?";
          return text + " WHERE id = ? AND outcome = 'running'";
        }();
        auto s = db.cached(sql);
        s->bind(1, finish.outcome).bind(2, finish.reason);
        if (metrics_text) s->bind(3, *metrics_text);
        else s->bind_null(3);
        s->bind(4, finish.samples_done).bind(5, finish.late_ticks).bind(6, finish.ended_at_ms);
        int index = 7;
        for (const char* name : metric_names) {
          std::optional<double> value;
          if (finish.metrics.is_object()) {
            const auto it = finish.metrics.find(name);
            if (it != finish.metrics.end() && it->is_number()) value = it->get<double>();
          }
          s->bind(index++, value);
        }
        s->bind(index, run_id).run();
      }
      if (db.changes() == 0) throw_not_running(db, run_id);
    });
  }

  int abort_running_runs(const std::string& reason, std::int64_t now_ms) override {
    return guarded("abort_running_runs", [&] {
      std::lock_guard lock(writer_->mutex);
      Database& db = writer_->db;
      db.cached(
            "UPDATE runs SET outcome = 'aborted', reason = ?, ended_at_ms = ?, samples_done = "
            "(SELECT coalesce(sum(c.sample_count), 0) FROM trace_chunks c WHERE c.run_id = runs.id) "
            "WHERE outcome = 'running'")
          ->bind(1, reason)
          .bind(2, now_ms)
          .run();
      return db.changes();
    });
  }

  RunPage list_runs(const RunQuery& query) override {
    return guarded("list_runs", [&] {
      if (query.limit < 1 || query.limit > 1000)
        throw StoreError("limit " + std::to_string(query.limit) + " is not in 1..1000");
      if (query.offset < 0) throw StoreError("offset " + std::to_string(query.offset) + " is negative");
      const sqlite::ListRunsSql sql = sqlite::list_runs_sql(query);
      std::lock_guard lock(reader_->mutex);
      Database& db = reader_->db;
      Transaction tx(db, Transaction::Kind::deferred);  // count and page from one snapshot
      RunPage page;
      {
        Statement count = db.prepare(sql.count);
        bind_all(count, sql.parameters);
        count.step();
        page.total = count.int64(0);
      }
      {
        Statement s = db.prepare(sql.page);
        const int n = bind_all(s, sql.parameters);
        s.bind(n + 1, query.limit).bind(n + 2, query.offset);
        while (s.step()) page.runs.push_back(read_summary(s));
      }
      tx.commit();
      return page;
    });
  }

  std::optional<RunDetail> get_run(std::int64_t run_id) override {
    return guarded("get_run " + std::to_string(run_id), [&]() -> std::optional<RunDetail> {
      std::lock_guard lock(reader_->mutex);
      Database& db = reader_->db;
      Transaction tx(db, Transaction::Kind::deferred);
      RunDetail d;
      {
        auto s = db.cached(std::string("SELECT ") + summary_columns +
                           ", r.document, r.columns FROM runs r JOIN users u ON u.id = r.owner_id "
                           "WHERE r.id = ?");
        s->bind(1, run_id);
        if (!s->step()) return std::nullopt;
        d.summary = read_summary(*s);
        d.document = nlohmann::json::parse(s->text(summary_column_count));
        d.columns = nlohmann::json::parse(s->text(summary_column_count + 1)).get<std::vector<std::string>>();
      }
      {
        auto s = db.cached(
            "SELECT sample, at_ms, change FROM run_changes WHERE run_id = ? ORDER BY sample, id");
        s->bind(1, run_id);
        while (s->step()) d.changes.push_back({s->int64(0), s->int64(1), nlohmann::json::parse(s->text(2))});
      }
      tx.commit();
      return d;
    });
  }

  std::vector<TraceChunk> trace_chunks(std::int64_t run_id) override {
    return guarded("trace_chunks of run " + std::to_string(run_id), [&] {
      std::lock_guard lock(reader_->mutex);
      auto s = reader_->db.cached(
          "SELECT first_sample, sample_count, data FROM trace_chunks WHERE run_id = ? "
          "ORDER BY chunk_index");
      s->bind(1, run_id);
      std::vector<TraceChunk> out;
      while (s->step()) {
        const auto data = s->blob(2);
        out.push_back({s->int64(0), s->int64(1), std::vector<unsigned char>(data.begin(), data.end())});
      }
      return out;
    });
  }

  std::optional<TraceChunk> trace_chunk(std::int64_t run_id, std::int64_t chunk_index) override {
    return guarded("trace chunk " + std::to_string(chunk_index) + " of run " + std::to_string(run_id),
                   [&]() -> std::optional<TraceChunk> {
                     std::lock_guard lock(reader_->mutex);
                     auto s = reader_->db.cached(
                         "SELECT first_sample, sample_count, data FROM trace_chunks WHERE run_id = ? AND chunk_index = ?");
                     s->bind(1, run_id).bind(2, chunk_index);
                     if (!s->step()) return std::nullopt;
                     const auto data = s->blob(2);
                     return TraceChunk{s->int64(0), s->int64(1), std::vector<unsigned char>(data.begin(), data.end())};
                   });
  }

  TraceExtent trace_extent(std::int64_t run_id) override {
    return guarded("trace extent of run " + std::to_string(run_id), [&] {
      std::lock_guard lock(reader_->mutex);
      auto s = reader_->db.cached(
          "SELECT count(*), coalesce(sum(sample_count), 0) FROM trace_chunks WHERE run_id = ?");
      s->bind(1, run_id);
      s->step();
      return TraceExtent{s->int64(0), s->int64(1)};
    });
  }

  std::int64_t stored_bytes(std::int64_t owner_id) override {
    return guarded("stored bytes of user " + std::to_string(owner_id), [&] {
      std::lock_guard lock(reader_->mutex);
      auto s = reader_->db.cached("SELECT coalesce(sum(stored_bytes), 0) FROM runs WHERE owner_id = ?");
      s->bind(1, owner_id);
      s->step();
      return s->int64(0);
    });
  }

  bool delete_run(std::int64_t run_id) override {
    return guarded("delete_run " + std::to_string(run_id), [&] {
      std::lock_guard lock(writer_->mutex);
      Database& db = writer_->db;
      db.cached("DELETE FROM runs WHERE id = ?")->bind(1, run_id).run();
      return db.changes() > 0;
    });
  }

  std::string server_secret(const std::string& name, std::size_t bytes) override {
    return guarded("server secret " + name, [&] {
      std::lock_guard lock(writer_->mutex);
      Database& db = writer_->db;
      Transaction tx(db);
      std::string value;
      {
        auto s = db.cached("SELECT value FROM server_secrets WHERE name = ?");
        s->bind(1, name);
        if (s->step()) {
          const auto b = s->blob(0);
          value.assign(reinterpret_cast<const char*>(b.data()), b.size());
        }
      }
      if (value.size() != bytes) {
        value.resize(bytes);
        randombytes_buf(value.data(), bytes);
        auto s = db.cached("INSERT OR REPLACE INTO server_secrets (name, value) VALUES (?, ?)");
        s->bind(1, name).bind_blob(2, std::span<const unsigned char>(reinterpret_cast<const unsigned char*>(value.data()), bytes));
        s->run();
      }
      tx.commit();
      return value;
    });
  }

  // -- maintenance ----------------------------------------------------------------------------

  void backup_to(const std::filesystem::path& destination) override {
    guarded("backup_to '" + destination.string() + "'", [&] {
      if (std::filesystem::exists(destination)) throw StoreError("the file exists already");
      // Written under a temporary name and renamed when complete: a backup file is never partial.
      std::filesystem::path partial = destination;
      partial += ".partial";
      std::filesystem::remove(partial);
      {
        Database target(partial.string(), SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX);
        sqlite3_backup* backup = nullptr;
        {
          std::lock_guard lock(writer_->mutex);
          backup = sqlite3_backup_init(target.get(), "main", writer_->db.get(), "main");
          if (backup == nullptr) sqlite::fail(target.get(), "starting the backup");
        }
        // sqlite3_backup_finish touches the source connection: under its mutex, even on errors.
        auto finish = [&] {
          std::lock_guard lock(writer_->mutex);
          return sqlite3_backup_finish(std::exchange(backup, nullptr));
        };
        try {
          for (;;) {
            int rc = 0;
            {
              // Pages written by this connection meanwhile are copied into the backup as they
              // change, so releasing the lock between steps lets sessions write without
              // restarting the backup.
              std::lock_guard lock(writer_->mutex);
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
      std::lock_guard lock(reader_->mutex);
      auto s = reader_->db.cached("PRAGMA integrity_check");
      std::string out;
      while (s->step()) {
        if (!out.empty()) out += '\n';
        out += s->text(0);
      }
      return out;
    });
  }

  int schema_version() override {
    return guarded("schema_version", [&] {
      std::lock_guard lock(reader_->mutex);
      return user_version(reader_->db);
    });
  }

 private:
  static constexpr int busy_timeout_ms = 5000;
  static constexpr int backup_pages_per_step = 256;
  // 16 MiB of page cache per connection (the default is 2 MiB): the runs table has an index
  // per sort key, and index pages that stay cached keep inserts and sorted walks cheap.
  static constexpr const char* cache_size_pragma = "PRAGMA cache_size = -16384";

  // The column count of a running run; throws when the run is absent or finished.
  static std::int64_t running_run_columns(Database& db, std::int64_t run_id) {
    auto s = db.cached("SELECT column_count, outcome FROM runs WHERE id = ?");
    s->bind(1, run_id);
    if (!s->step()) throw StoreError("no such run");
    if (s->text(1) != "running")
      throw StoreError("the run has ended (outcome " + in_quotes(s->text(1)) + ")");
    return s->int64(0);
  }

  [[noreturn]] static void throw_not_running(Database& db, std::int64_t run_id) {
    running_run_columns(db, run_id);
    throw StoreError("the run is not running");
  }

  static int bind_all(Statement& s, const std::vector<sqlite::QueryValue>& values) {
    int index = 0;
    for (const auto& v : values) {
      ++index;
      std::visit([&](const auto& x) { s.bind(index, x); }, v);
    }
    return index;
  }

  std::shared_ptr<Connection> writer_;
  std::shared_ptr<Connection> reader_;
  std::unique_ptr<CourseStore> courses_;   // uses both connections: destroyed first
};

}  // namespace

std::unique_ptr<Store> open_sqlite_store(const std::filesystem::path& path,
                                         const std::filesystem::path& migrations_dir) {
  return guarded("opening store '" + path.string() + "'", [&]() -> std::unique_ptr<Store> {
    const auto migrations = list_migrations(migrations_dir);
    return std::make_unique<SqliteStore>(path, migrations);
  });
}

int latest_migration(const std::filesystem::path& migrations_dir) {
  const auto migrations = list_migrations(migrations_dir);
  return migrations.empty() ? 0 : migrations.back().number;
}

}  // namespace maglev::server
