// The migration runner of the SQL store (internal to maglev_server): the schema lives in
// migrations/NNNN_title.sql for SQLite and migrations/postgresql/NNNN_title.sql for PostgreSQL
// (the same numbers and titles), applied in order, each in its own transaction; the database's
// schema version (SQLite's PRAGMA user_version, PostgreSQL's maglev_schema table) is the last
// applied (docs/storage.md).
#pragma once

#include "sql.h"

#include <filesystem>
#include <vector>

namespace maglev::server::sql {

struct Migration {
  int number = 0;
  std::filesystem::path path;
};

// Every NNNN_title.sql of the directory, by number; 1..N without gaps or duplicates (StoreError
// otherwise, and when the directory does not exist).
std::vector<Migration> list_migrations(const std::filesystem::path& dir);

// The directory of the dialect's migrations under the migrations directory: itself for SQLite,
// its postgresql/ for PostgreSQL.
std::filesystem::path migrations_of(const std::filesystem::path& dir, Dialect dialect);

// Refuses (StoreError) a database whose schema is newer than the migrations; returns its
// version.
int check_version(Database& db, const std::vector<Migration>& migrations);

// Applies every migration numbered above the database's version, each in its own immediate
// transaction (the script, then the new schema version); one applied meanwhile by another
// process or server (seen under the write lock) is skipped.
void migrate(Database& db, const std::vector<Migration>& migrations);

}  // namespace maglev::server::sql
