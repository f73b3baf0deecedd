// The SQLite engine of sql.h (sqlite.h): its Cursor over sqlite3_stmt and its Database.
#include "sqlite.h"

#include <limits>

namespace maglev::server::sqlite {
namespace {

const sqlite3_destructor_type transient =
    reinterpret_cast<sqlite3_destructor_type>(static_cast<std::intptr_t>(-1));  // SQLITE_TRANSIENT

sql::Failure failure_of(int code) {
  switch (code) {
    case SQLITE_CONSTRAINT_UNIQUE:
    case SQLITE_CONSTRAINT_PRIMARYKEY: return sql::Failure::unique;
    case SQLITE_CONSTRAINT_FOREIGNKEY: return sql::Failure::foreign_key;
    case SQLITE_CONSTRAINT_CHECK: return sql::Failure::check;
    case SQLITE_CONSTRAINT_NOTNULL: return sql::Failure::not_null;
    default: break;
  }
  switch (code & 0xff) {
    case SQLITE_BUSY:
    case SQLITE_LOCKED: return sql::Failure::busy;
    case SQLITE_FULL: return sql::Failure::full;
    default: return sql::Failure::other;
  }
}

class SqliteCursor final : public sql::Cursor {
 public:
  SqliteCursor(sqlite3* db, std::string_view sql, bool persistent) : db_(db) {
    if (sql.size() > static_cast<std::size_t>(std::numeric_limits<int>::max()))
      throw StoreError("SQL text too long");
    const unsigned flags = persistent ? SQLITE_PREPARE_PERSISTENT : 0u;
    if (sqlite3_prepare_v3(db, sql.data(), static_cast<int>(sql.size()), flags, &stmt_, nullptr) != SQLITE_OK)
      fail(db, "preparing [" + sql::shorten(sql) + "]");
    if (stmt_ == nullptr) throw StoreError("preparing [" + sql::shorten(sql) + "]: no statement in the text");
  }
  ~SqliteCursor() override { sqlite3_finalize(stmt_); }
  SqliteCursor(const SqliteCursor&) = delete;
  SqliteCursor& operator=(const SqliteCursor&) = delete;

  void bind_int64(int index, std::int64_t value) override {
    if (sqlite3_bind_int64(stmt_, index, value) != SQLITE_OK) fail_here("binding an integer");
  }
  void bind_double(int index, double value) override {
    if (sqlite3_bind_double(stmt_, index, value) != SQLITE_OK) fail_here("binding a real");
  }
  void bind_text(int index, std::string_view text) override {
    // A null pointer would bind NULL; an empty text must stay an empty text.
    const char* data = text.data() != nullptr ? text.data() : "";
    if (sqlite3_bind_text64(stmt_, index, data, static_cast<sqlite3_uint64>(text.size()), transient, SQLITE_UTF8) !=
        SQLITE_OK)
      fail_here("binding a text");
  }
  void bind_blob(int index, Blob data) override {
    const int rc = data.empty() ? sqlite3_bind_zeroblob(stmt_, index, 0)
                                : sqlite3_bind_blob64(stmt_, index, data.data(),
                                                      static_cast<sqlite3_uint64>(data.size()), transient);
    if (rc != SQLITE_OK) fail_here("binding a blob");
  }
  void bind_null(int index) override {
    if (sqlite3_bind_null(stmt_, index) != SQLITE_OK) fail_here("binding NULL");
  }
  bool step() override {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    fail_here("executing");
  }
  void reset() noexcept override {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }
  bool is_null(int column) const override { return sqlite3_column_type(stmt_, column) == SQLITE_NULL; }
  std::int64_t int64(int column) const override { return sqlite3_column_int64(stmt_, column); }
  double real(int column) const override { return sqlite3_column_double(stmt_, column); }
  std::string text(int column) const override {
    const auto* p = sqlite3_column_text(stmt_, column);
    const int n = sqlite3_column_bytes(stmt_, column);
    if (p == nullptr) return {};
    return std::string(reinterpret_cast<const char*>(p), static_cast<std::size_t>(n));
  }
  Blob blob(int column) const override {
    const void* p = sqlite3_column_blob(stmt_, column);
    const int n = sqlite3_column_bytes(stmt_, column);
    if (p == nullptr || n <= 0) return {};
    return {static_cast<const unsigned char*>(p), static_cast<std::size_t>(n)};
  }
  std::string sql() const override { return sqlite3_sql(stmt_); }
  int storage_class(int column) const { return sqlite3_column_type(stmt_, column); }

 private:
  [[noreturn]] void fail_here(std::string_view what) const {
    fail(db_, std::string(what) + " [" + sql::shorten(sqlite3_sql(stmt_)) + "]");
  }
  sqlite3* db_ = nullptr;
  sqlite3_stmt* stmt_ = nullptr;
};

}  // namespace

int storage_class(const Statement& statement, int column) {
  const auto* cursor = dynamic_cast<const SqliteCursor*>(&statement.cursor());
  if (cursor == nullptr) throw StoreError("storage_class: not an SQLite statement");
  return cursor->storage_class(column);
}

void fail(sqlite3* db, std::string_view what) {
  const char* message = db != nullptr ? sqlite3_errmsg(db) : "out of memory";
  const int code = db != nullptr ? sqlite3_extended_errcode(db) : SQLITE_NOMEM;
  throw Error(std::string(what) + ": " + message, failure_of(code), code);
}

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
  clear_cache();  // finalize every cached statement before closing
  sqlite3_close_v2(db_);
}

std::unique_ptr<sql::Cursor> Database::open_cursor(std::string_view sql, bool persistent) {
  return std::make_unique<SqliteCursor>(db_, sql, persistent);
}

std::int64_t Database::inserted_id(Statement& s) {
  s.run();
  return last_insert_rowid();
}

void Database::exec(const std::string& sql, std::string_view what) {
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, nullptr) != SQLITE_OK) fail(db_, what);
}

void Database::exec_quietly(const std::string& sql) noexcept { sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, nullptr); }

void Database::begin(sql::TransactionKind kind) {
  cached(kind == sql::TransactionKind::immediate ? "BEGIN IMMEDIATE" : "BEGIN DEFERRED")->run();
}

int Database::schema_version() {
  const auto version = one<std::int64_t>("PRAGMA user_version");
  if (!version) throw StoreError("PRAGMA user_version returned nothing");
  return static_cast<int>(*version);
}

void Database::set_schema_version(int version) {
  exec("PRAGMA user_version = " + std::to_string(version), "setting PRAGMA user_version");
}

std::int64_t Database::last_insert_rowid() const { return sqlite3_last_insert_rowid(db_); }

int Database::changes() const { return sqlite3_changes(db_); }

int Database::extended_errcode() const { return sqlite3_extended_errcode(db_); }

bool Database::in_transaction() const { return sqlite3_get_autocommit(db_) == 0; }

}  // namespace maglev::server::sqlite
