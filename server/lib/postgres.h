// The PostgreSQL engine of the query layer (sql.h), internal to maglev_server, on libpq:
// postgres::Database is one connection (a postgresql:// URL) with its Cursors. A Cursor
// rewrites the ?/?N parameters to $N once, binds every parameter in binary (int8, float8,
// text, bytea), runs at the first step (a cached statement prepared once per connection and
// parameter types, then executed by name; a fresh one with PQexecParams) and reads the rows as
// text.
//   - Writers (TransactionKind::immediate) take one transaction-scoped advisory lock that every
//     maglev-lab server on the database takes: the single-writer discipline of SQLite, across
//     the cluster, so a read-then-write inside a transaction sees no other writer meanwhile.
//   - A lost connection is reset before the next statement outside a transaction; inside one
//     every statement but ROLLBACK fails until the transaction ends, so a transaction is never
//     finished on a fresh connection in autocommit.
//   - COMMIT of a transaction that an error aborted (PostgreSQL answers it with ROLLBACK) throws.
// Timeouts: connect 10 s, a statement (a wait for a lock included) 60 s, a transaction left
// idle 60 s.
#pragma once

#include "sql.h"

#include <libpq-fe.h>

#include <cstdint>
#include <string>
#include <string_view>

namespace maglev::server::postgres {

// The advisory lock key of the writers (the bytes of "maglev").
inline constexpr std::int64_t write_lock_key = 0x6d61676c6576;

// `url` in quotes with its password, if any, replaced by *** (for messages and logs).
std::string redacted(const std::string& url);

// The ?/?N parameters of `sql` renumbered $1.. (outside quotes and comments), and the number
// of parameters. A plain ? takes the number after the largest so far, as in SQLite.
struct Numbered {
  std::string sql;
  int parameters = 0;
};
Numbered number_parameters(std::string_view sql);

class Database final : public sql::Database {
 public:
  // Connects (StoreError naming the redacted URL and libpq's message when it cannot).
  // read_only: every transaction of the connection read-only (again after a reconnection).
  explicit Database(const std::string& url, bool read_only = false);
  ~Database() override;

  PGconn* get() const { return conn_; }

  sql::Dialect dialect() const override { return sql::Dialect::postgresql; }
  void exec(const std::string& sql, std::string_view what) override;
  void exec_quietly(const std::string& sql) noexcept override;
  int changes() const override { return changes_; }
  bool in_transaction() const override { return in_transaction_; }
  void begin(sql::TransactionKind kind) override;
  int schema_version() override;  // the maglev_schema table's version; 0 without the table
  void set_schema_version(int version) override;

  // For the cursors: runs one statement with its parameters (types, values, lengths, all in
  // binary) and returns its result (PGRES_COMMAND_OK or PGRES_TUPLES_OK), which the caller
  // PQclears; throws sql::Error naming `what` on anything else.
  PGresult* execute(const std::string& sql, int count, const unsigned* types, const char* const* values,
                    const int* lengths, std::string_view what);
  // Prepares `sql` under a new name on this connection; executes a prepared statement.
  std::string prepare_named(const std::string& sql, int count, const unsigned* types, std::string_view what);
  PGresult* execute_prepared(const std::string& name, const std::string& sql, int count, const char* const* values,
                             const int* lengths, std::string_view what);
  // Resets a lost connection outside a transaction; throws inside one (but for ROLLBACK).
  void ensure_connected(std::string_view sql);
  // +1 at every reconnection: the prepared statements of an older generation are gone.
  std::uint64_t generation() const { return generation_; }

 protected:
  std::unique_ptr<sql::Cursor> open_cursor(std::string_view sql, bool persistent) override;
  std::string insert_text(std::string_view sql) const override;
  std::int64_t inserted_id(sql::Statement& s) override;

 private:
  // Checks a result; on success notes the changes and the transaction state.
  PGresult* checked(PGresult* result, const std::string& sql, std::string_view what);
  void set_up();
  // in_transaction_ from the connection's state after `sql` ran (or failed).
  void note_transaction(std::string_view sql);

  std::string url_;
  bool read_only_ = false;
  PGconn* conn_ = nullptr;
  int changes_ = 0;
  bool in_transaction_ = false;
  std::uint64_t generation_ = 1, prepared_ = 0;
};

}  // namespace maglev::server::postgres
