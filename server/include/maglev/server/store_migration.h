// Moving an SQLite lab to PostgreSQL (maglev-lab migrate-store, docs/scale-out.md): every table
// of the SQLite database copied row by row into an empty PostgreSQL database of the same schema
// version, in one PostgreSQL transaction, then verified: the row count of every table, and
// digests of the runs (their ids, owners, outcomes, samples and documents) and of the traces
// (every chunk's bytes, in order) read back from both sides. The servers' runtime tables
// (lab_servers, live_sessions) are not copied: a stopped lab has none worth keeping.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace maglev::server {

struct CopiedTable {
  std::string name;
  std::int64_t rows = 0;
};

struct StoreMigrationReport {
  std::vector<CopiedTable> tables;   // in the order they were copied
  std::string runs_digest;           // hex, equal on both sides
  std::string traces_digest;         // hex, equal on both sides
  std::int64_t trace_bytes = 0;
  int schema_version = 0;
};

// Copies the SQLite database at `from` (brought to the current schema first, as a server start
// would) into the PostgreSQL database `to_url` (migrated; it must hold no users and no runs).
// Throws StoreError naming what failed: the target not empty, a table or a row, or a count or
// digest that differs after the copy (then nothing of the copy stands: the transaction is not
// committed). `progress` gets a line per table.
StoreMigrationReport migrate_store(const std::filesystem::path& from, const std::string& to_url,
                                   const std::filesystem::path& migrations_dir,
                                   const std::function<void(const std::string&)>& progress = {});

}  // namespace maglev::server
