// Thin RAII wrappers over the SQLite C API for the SQLite store (internal to maglev_server):
// Database (one connection, with a cache of prepared statements), Statement (one prepared
// statement: bind by index, step, read columns) and Transaction (BEGIN ... COMMIT, rolled back
// when left by an exception). Every failure throws StoreError naming what failed, with
// sqlite3_errmsg. Not thread-safe by themselves: the store guards each Database with a mutex.
#pragma once

#include "maglev/server/course_store.h"
#include "maglev/server/store.h"

#include <sqlite3.h>

#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <variant>
#include <vector>

namespace maglev::server::sqlite {

// Throws StoreError("<what>: <sqlite3_errmsg(db)>").
[[noreturn]] void fail(sqlite3* db, std::string_view what);

class Statement {
 public:
  // `persistent`: kept for long (a cached statement; SQLITE_PREPARE_PERSISTENT).
  Statement(sqlite3* db, std::string_view sql, bool persistent = false);
  ~Statement();
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  Statement(Statement&& other) noexcept;
  Statement& operator=(Statement&& other) noexcept;

  // Parameters are numbered from 1, as in sqlite3_bind_*.
  Statement& bind(int index, std::int64_t value);
  Statement& bind(int index, int value) { return bind(index, static_cast<std::int64_t>(value)); }
  Statement& bind(int index, double value);
  Statement& bind(int index, std::string_view text);  // copied (SQLITE_TRANSIENT)
  Statement& bind(int index, const std::string& text) { return bind(index, std::string_view(text)); }
  Statement& bind(int index, const char* text) { return bind(index, std::string_view(text)); }
  Statement& bind_blob(int index, std::span<const unsigned char> data);
  Statement& bind_null(int index);
  Statement& bind(int index, const std::optional<double>& value);

  // One step: true when a row is available, false when the statement is done.
  bool step();
  // Steps to the end, ignoring any rows.
  void run();
  // Back to the start with every binding cleared (never throws: the error, if any, was
  // reported by step()).
  void reset() noexcept;

  // Columns are numbered from 0, as in sqlite3_column_*.
  bool is_null(int column) const;
  std::int64_t int64(int column) const;
  double real(int column) const;
  std::string text(int column) const;
  std::optional<std::int64_t> optional_int64(int column) const;
  std::span<const unsigned char> blob(int column) const;  // valid until the next step/reset

  std::string sql() const;
  sqlite3_stmt* get() const { return stmt_; }

 private:
  [[noreturn]] void fail_here(std::string_view what) const;
  sqlite3* db_ = nullptr;
  sqlite3_stmt* stmt_ = nullptr;
};

// A cached statement lent by Database::cached: reset (bindings cleared, read locks released)
// when the lease ends, so the statement never keeps a transaction open.
class StatementLease {
 public:
  explicit StatementLease(Statement& statement) : statement_(&statement) {}
  ~StatementLease() { statement_->reset(); }
  StatementLease(const StatementLease&) = delete;
  StatementLease& operator=(const StatementLease&) = delete;
  Statement* operator->() const { return statement_; }
  Statement& operator*() const { return *statement_; }

 private:
  Statement* statement_;
};

class Database {
 public:
  // sqlite3_open_v2(path, flags); extended result codes on.
  Database(const std::string& path, int flags);
  ~Database();
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  sqlite3* get() const { return db_; }
  const std::string& path() const { return path_; }

  // Runs SQL text that may hold several statements and binds nothing (sqlite3_exec): pragmas,
  // BEGIN/COMMIT and migration scripts only, never text built from user input.
  void exec(const std::string& sql, std::string_view what);
  // A fresh prepared statement, finalized with the returned object.
  Statement prepare(std::string_view sql);
  // A prepared statement kept for the life of the connection, keyed by its SQL text.
  StatementLease cached(std::string_view sql);

  std::int64_t last_insert_rowid() const;
  int changes() const;
  // Extended result code of the last failed call on this connection.
  int extended_errcode() const;

 private:
  std::string path_;
  sqlite3* db_ = nullptr;
  std::unordered_map<std::string, std::unique_ptr<Statement>> cache_;
};

class Transaction {
 public:
  enum class Kind { deferred, immediate };
  // BEGIN DEFERRED (readers: the snapshot starts at the first read) or BEGIN IMMEDIATE
  // (writers: takes the write lock at once, so a busy database fails here, not mid-way).
  // Inside a transaction already open on the connection (Store::write_batch) it is a
  // SAVEPOINT instead: its commit releases it into the outer transaction, and its rollback
  // undoes only its own statements.
  explicit Transaction(Database& db, Kind kind = Kind::immediate);
  // Rolls back unless committed.
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void commit();

 private:
  Database& db_;
  bool open_ = false;
  bool nested_ = false;
};

// The SQL of SqliteStore::list_runs, exposed for tests (EXPLAIN QUERY PLAN). Only fixed text
// chosen from the query's fields: every value is a parameter. `count` binds `parameters`;
// `page` binds `parameters`, then the limit and the offset. Throws StoreError on an unknown
// sort key.
using QueryValue = std::variant<std::int64_t, std::string>;
struct ListRunsSql {
  std::string count;
  std::string page;
  std::vector<QueryValue> parameters;
};
ListRunsSql list_runs_sql(const RunQuery& query);

// The course part of the store (sqlite_course_store.cpp) on the store's two connections, each
// used under its mutex (the same connection and mutex twice for ":memory:").
std::unique_ptr<CourseStore> make_course_store(std::recursive_mutex& write_mutex, Database& writer,
                                               std::recursive_mutex& read_mutex, Database& reader);

}  // namespace maglev::server::sqlite
