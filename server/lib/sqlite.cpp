// The RAII wrappers of sqlite.h: Statement, Database, Savepoint and Transaction.
#include "sqlite.h"

#include <algorithm>
#include <limits>

namespace maglev::server::sqlite {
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
  const int code = db != nullptr ? sqlite3_extended_errcode(db) : SQLITE_NOMEM;
  throw Error(std::string(what) + ": " + message, code);
}

// -- Statement --------------------------------------------------------------------------------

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

void Statement::fail_no_row() const {
  throw StoreError("no row from [" + shorten(sqlite3_sql(stmt_)) + "]");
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

Statement& Statement::bind(int index, Blob data) {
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

Blob Statement::blob(int column) const {
  const void* p = sqlite3_column_blob(stmt_, column);
  const int n = sqlite3_column_bytes(stmt_, column);
  if (p == nullptr || n <= 0) return {};
  return {static_cast<const unsigned char*>(p), static_cast<std::size_t>(n)};
}

std::string Statement::sql() const { return sqlite3_sql(stmt_); }

// -- Database ---------------------------------------------------------------------------------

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

bool Database::in_transaction() const { return sqlite3_get_autocommit(db_) == 0; }

// -- Savepoint and Transaction ----------------------------------------------------------------

Savepoint::Savepoint(Database& db, const std::string& name)
    : db_(db), release_("RELEASE " + name), rollback_to_("ROLLBACK TO " + name) {
  db_.cached("SAVEPOINT " + name)->run();
  open_ = true;
}

void Savepoint::release() {
  db_.cached(release_)->run();
  open_ = false;
}

void Savepoint::rollback() noexcept {
  if (!open_) return;
  open_ = false;
  // An error may already have rolled the whole transaction back (SQLITE_FULL, SQLITE_IOERR, ...).
  if (!db_.in_transaction()) return;
  sqlite3_exec(db_.get(), rollback_to_.c_str(), nullptr, nullptr, nullptr);
  sqlite3_exec(db_.get(), release_.c_str(), nullptr, nullptr, nullptr);
}

Transaction::Transaction(Database& db, Kind kind) : db_(db) {
  if (db_.in_transaction()) nested_.emplace(db_, "nested");
  else db_.cached(kind == Kind::immediate ? "BEGIN IMMEDIATE" : "BEGIN DEFERRED")->run();
  open_ = true;
}

Transaction::~Transaction() {
  if (nested_) return;  // the savepoint rolls itself back unless released
  // An error may already have rolled the transaction back (SQLITE_FULL, SQLITE_IOERR, ...).
  if (!open_ || !db_.in_transaction()) return;
  sqlite3_exec(db_.get(), "ROLLBACK", nullptr, nullptr, nullptr);
}

void Transaction::commit() {
  if (nested_) nested_->release();
  else db_.cached("COMMIT")->run();
  open_ = false;
}

}  // namespace maglev::server::sqlite
