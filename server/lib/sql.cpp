// The engine-neutral part of sql.h: the statement cache, Savepoint and Transaction.
#include "sql.h"

#include <algorithm>

namespace maglev::server::sql {

std::string shorten(std::string_view sql) {
  std::string s(sql.substr(0, 80));
  std::replace(s.begin(), s.end(), '\n', ' ');
  if (sql.size() > 80) s += "...";
  return s;
}

StatementLease Database::cached(std::string_view sql) {
  auto it = cache_.find(std::string(sql));
  if (it == cache_.end())
    it = cache_.emplace(std::string(sql), std::make_unique<Statement>(open_cursor(sql, true))).first;
  return StatementLease(*it->second);
}

// -- Savepoint and Transaction ----------------------------------------------------------------

Savepoint::Savepoint(Database& db, const std::string& name)
    : db_(db), release_("RELEASE SAVEPOINT " + name), rollback_to_("ROLLBACK TO SAVEPOINT " + name) {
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
  // An error may already have rolled the whole transaction back (SQLITE_FULL, a lost
  // PostgreSQL connection, ...).
  if (!db_.in_transaction()) return;
  db_.exec_quietly(rollback_to_);
  db_.exec_quietly(release_);
}

Transaction::Transaction(Database& db, Kind kind) : db_(db) {
  if (db_.in_transaction()) nested_.emplace(db_, "nested");
  else db_.begin(kind);
  open_ = true;
}

Transaction::~Transaction() {
  if (nested_) return;  // the savepoint rolls itself back unless released
  // An error may already have rolled the transaction back (SQLITE_FULL, SQLITE_IOERR, ...).
  if (!open_ || !db_.in_transaction()) return;
  db_.exec_quietly("ROLLBACK");
}

void Transaction::commit() {
  if (nested_) nested_->release();
  else db_.cached("COMMIT")->run();
  open_ = false;
}

}  // namespace maglev::server::sql
