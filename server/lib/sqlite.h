// The SQLite engine of the query layer (sql.h), internal to maglev_server: sqlite::Database is
// one connection (sqlite3_open_v2) with its Cursors over sqlite3_stmt. The store's SQLite
// specifics (WAL, pragmas, the online backup) are in sql_store.cpp; the rig station's spool
// (station_runner.cpp) uses it directly.
#pragma once

#include "sql.h"

#include <sqlite3.h>

#include <cstdint>
#include <string>
#include <string_view>

namespace maglev::server::sqlite {

using sql::Blob;
using sql::Error;
using sql::Row;
using sql::Savepoint;
using sql::spread;
using sql::Statement;
using sql::Transaction;

// Throws Error("<what>: <sqlite3_errmsg(db)>", its Failure, sqlite3_extended_errcode(db)).
[[noreturn]] void fail(sqlite3* db, std::string_view what);

// The storage class of a column of the current row of an SQLite statement (SQLITE_INTEGER,
// SQLITE_FLOAT, SQLITE_TEXT, SQLITE_BLOB, SQLITE_NULL).
int storage_class(const Statement& statement, int column);

class Database final : public sql::Database {
 public:
  // sqlite3_open_v2(path, flags); extended result codes on.
  Database(const std::string& path, int flags);
  ~Database() override;

  sqlite3* get() const { return db_; }
  const std::string& path() const { return path_; }

  sql::Dialect dialect() const override { return sql::Dialect::sqlite; }
  void exec(const std::string& sql, std::string_view what) override;
  void exec_quietly(const std::string& sql) noexcept override;
  int changes() const override;
  bool in_transaction() const override;
  void begin(sql::TransactionKind kind) override;
  int schema_version() override;  // PRAGMA user_version
  void set_schema_version(int version) override;

  std::int64_t last_insert_rowid() const;
  // Extended result code of the last failed call on this connection.
  int extended_errcode() const;

 protected:
  std::unique_ptr<sql::Cursor> open_cursor(std::string_view sql, bool persistent) override;
  std::int64_t inserted_id(Statement& s) override;

 private:
  std::string path_;
  sqlite3* db_ = nullptr;
};

}  // namespace maglev::server::sqlite
