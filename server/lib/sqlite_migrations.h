// The migration runner of the SQLite store (internal to maglev_server): the schema lives in
// migrations/NNNN_title.sql, applied in order, each in its own transaction, and the database's
// PRAGMA user_version is its schema version (docs/storage.md).
#pragma once

#include "sqlite.h"

#include <filesystem>
#include <vector>

namespace maglev::server::sqlite {

struct Migration {
  int number = 0;
  std::filesystem::path path;
};

// Every NNNN_title.sql of the directory, by number; 1..N without gaps or duplicates (StoreError
// otherwise, and when the directory does not exist).
std::vector<Migration> list_migrations(const std::filesystem::path& dir);

// PRAGMA user_version.
int user_version(Database& db);

// Refuses (StoreError) a database whose schema is newer than the migrations; returns its
// version.
int check_version(Database& db, const std::vector<Migration>& migrations);

// Applies every migration numbered above the database's version, each in its own transaction
// (BEGIN IMMEDIATE, the script, PRAGMA user_version = N, COMMIT); one applied meanwhile by
// another process (seen under the write lock) is skipped.
void migrate(Database& db, const std::vector<Migration>& migrations);

}  // namespace maglev::server::sqlite
