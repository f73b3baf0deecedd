// migrate_store (store_migration.h): SQLite to PostgreSQL, table by table in foreign-key order,
// verified by counts and digests before the commit.
#include "maglev/server/store_migration.h"

#include "maglev/server/store.h"
#include "postgres.h"
#include "sql.h"
#include "sqlite.h"

#include <sodium.h>

#include <algorithm>
#include <map>
#include <set>

namespace maglev::server {
namespace {

// Not copied: the servers' runtime state.
const std::set<std::string> kRuntimeTables = {"lab_servers", "live_sessions", "station_links"};

struct Table {
  std::string name;
  std::vector<std::string> columns;
  std::set<std::string> parents;   // tables its foreign keys point at
};

std::vector<Table> tables_of(sqlite::Database& db) {
  std::vector<Table> out;
  const auto names = db.all("SELECT name FROM sqlite_schema WHERE type = 'table' AND name NOT LIKE 'sqlite_%' ORDER BY name",
                            [](const sql::Row& r) { return r.text(0); });
  for (const auto& name : names) {
    if (kRuntimeTables.count(name)) continue;
    Table t{name, {}, {}};
    // Lower case: PostgreSQL folds the migrations' unquoted names (metric_current_estimate_mae_A).
    db.prepare("SELECT lower(name) FROM pragma_table_info(?) ORDER BY cid").bind(1, name).each([&](const sql::Row& r) {
      t.columns.push_back(r.text(0));
    });
    db.prepare("SELECT \"table\" FROM pragma_foreign_key_list(?)").bind(1, name).each([&](const sql::Row& r) {
      if (r.text(0) != name) t.parents.insert(r.text(0));
    });
    out.push_back(std::move(t));
  }
  // Parents first.
  std::vector<Table> ordered;
  std::set<std::string> done;
  while (ordered.size() < out.size()) {
    bool progressed = false;
    for (const auto& t : out) {
      if (done.count(t.name)) continue;
      if (std::all_of(t.parents.begin(), t.parents.end(), [&](const std::string& p) { return done.count(p) || kRuntimeTables.count(p); })) {
        ordered.push_back(t);
        done.insert(t.name);
        progressed = true;
      }
    }
    if (!progressed) throw StoreError("the tables' foreign keys form a cycle");
  }
  return ordered;
}

std::string quoted(const std::string& name) { return "\"" + name + "\""; }

std::int64_t copy_table(sqlite::Database& from, sql::Database& to, const Table& t) {
  std::string columns, params;
  for (std::size_t i = 0; i < t.columns.size(); ++i) {
    columns += (i ? ", " : "") + quoted(t.columns[i]);
    params += i ? ", ?" : "?";
  }
  auto read = from.prepare("SELECT " + columns + " FROM " + quoted(t.name));
  auto write = to.prepare("INSERT INTO " + quoted(t.name) + " (" + columns + ") VALUES (" + params + ")");
  std::int64_t rows = 0;
  while (read.step()) {
    for (int c = 0; c < static_cast<int>(t.columns.size()); ++c) {
      const int index = c + 1;
      // The source's values as SQLite stored them: an integer, a real, a text, a blob or NULL.
      switch (sqlite::storage_class(read, c)) {
        case SQLITE_INTEGER: write.bind(index, read.int64(c)); break;
        case SQLITE_FLOAT: write.bind(index, read.real(c)); break;
        case SQLITE_TEXT: write.bind(index, read.text(c)); break;
        case SQLITE_BLOB: write.bind(index, read.blob(c)); break;
        default: write.bind_null(index); break;
      }
    }
    try {
      write.run();
    } catch (const StoreError& e) {
      throw StoreError("copying table " + t.name + ", row " + std::to_string(rows + 1) + ": " + e.what());
    }
    write.reset();
    ++rows;
  }
  return rows;
}

// A digest of the rows a query yields: its first `text_columns` columns as text (integers and
// texts read the same from both engines), then, when `blob`, one more column's bytes.
std::string digest(sql::Database& db, const std::string& query, int text_columns, bool blob,
                   std::int64_t* bytes = nullptr) {
  crypto_generichash_state state;
  crypto_generichash_init(&state, nullptr, 0, 32);
  auto s = db.prepare(query);
  const unsigned char separator = 0;
  while (s.step()) {
    for (int c = 0; c < text_columns; ++c) {
      const std::string v = s.is_null(c) ? std::string("\x01NULL") : s.text(c);
      crypto_generichash_update(&state, reinterpret_cast<const unsigned char*>(v.data()), v.size());
      crypto_generichash_update(&state, &separator, 1);
    }
    if (blob) {
      const auto b = s.blob(text_columns);
      if (bytes) *bytes += static_cast<std::int64_t>(b.size());
      crypto_generichash_update(&state, b.data(), b.size());
    }
  }
  unsigned char out[32];
  crypto_generichash_final(&state, out, sizeof out);
  char hex[65];
  sodium_bin2hex(hex, sizeof hex, out, sizeof out);
  return hex;
}

constexpr const char* runs_query =
    "SELECT id, owner_id, outcome, samples_done, document, coalesce(ended_at_ms, -1) FROM runs ORDER BY id";
// One run's chunks at a time: a lab's traces may not fit in memory at once.
constexpr const char* trace_runs_query = "SELECT DISTINCT run_id FROM trace_chunks ORDER BY run_id";
std::string traces_query(std::int64_t run) {
  return "SELECT run_id, chunk_index, first_sample, data FROM trace_chunks WHERE run_id = " + std::to_string(run) +
         " ORDER BY chunk_index";
}

// The digest of every run's trace digest, in run order.
std::string traces_digest(sql::Database& db, std::int64_t* bytes) {
  std::string all;
  const auto runs = db.prepare(trace_runs_query).all([](const sql::Row& r) { return r.int64(0); });
  for (const auto run : runs) all += digest(db, traces_query(run), 3, true, bytes);
  crypto_generichash_state state;
  crypto_generichash_init(&state, nullptr, 0, 32);
  crypto_generichash_update(&state, reinterpret_cast<const unsigned char*>(all.data()), all.size());
  unsigned char out[32];
  crypto_generichash_final(&state, out, sizeof out);
  char hex[65];
  sodium_bin2hex(hex, sizeof hex, out, sizeof out);
  return hex;
}

}  // namespace

StoreMigrationReport migrate_store(const std::filesystem::path& from, const std::string& to_url,
                                   const std::filesystem::path& migrations_dir,
                                   const std::function<void(const std::string&)>& progress) {
  if (!std::filesystem::is_regular_file(from)) throw StoreError("no SQLite database at '" + from.string() + "'");
  if (!is_postgresql_url(to_url)) throw StoreError("--to must be a postgresql:// URL");
  StoreMigrationReport report;
  {
    // Both brought to the current schema, as a server start would.
    auto source = open_sqlite_store(from, migrations_dir);
    auto target = open_postgresql_store(to_url, migrations_dir);
    report.schema_version = source->schema_version();
    if (target->schema_version() != report.schema_version)
      throw StoreError("the schema versions differ: SQLite " + std::to_string(report.schema_version) + ", PostgreSQL " +
                       std::to_string(target->schema_version()));
    if (target->count_users() > 0 || target->list_runs({}).total > 0)
      throw StoreError("the PostgreSQL database " + describe_database(to_url) +
                       " is not empty (it has users or runs): migrate into a new database");
  }
  sqlite::Database src(from.string(), SQLITE_OPEN_READONLY);
  postgres::Database dst(to_url);
  // A large lab takes longer than the server's 60 s bounds on a statement and an idle
  // transaction (the digests of the SQLite side run inside the PostgreSQL transaction).
  dst.exec("SET statement_timeout = 0; SET idle_in_transaction_session_timeout = 0", "lifting the timeouts");
  src.begin(sql::TransactionKind::deferred);   // one snapshot of the source
  sql::Transaction tx(dst);
  for (const auto& t : tables_of(src)) {
    const std::int64_t rows = copy_table(src, dst, t);
    const auto copied = dst.row<std::int64_t>("SELECT count(*) FROM " + quoted(t.name));
    if (copied != rows)
      throw StoreError("table " + t.name + ": " + std::to_string(rows) + " rows read, " + std::to_string(copied) + " in PostgreSQL");
    report.tables.push_back({t.name, rows});
    if (progress) progress(t.name + ": " + std::to_string(rows) + " rows");
    // Identity columns go on after the copied ids.
    if (std::find(t.columns.begin(), t.columns.end(), "id") != t.columns.end() &&
        dst.row<std::int64_t>("SELECT count(*) FROM information_schema.columns WHERE table_schema = current_schema() "
                              "AND table_name = ? AND column_name = 'id' AND is_identity = 'YES'",
                              t.name) > 0)
      dst.exec("SELECT setval(pg_get_serial_sequence('" + t.name + "', 'id'), coalesce((SELECT max(id) FROM " +
                   quoted(t.name) + "), 0) + 1, false)",
               "moving the ids of " + t.name + " on");
  }
  std::int64_t source_bytes = 0, target_bytes = 0;
  report.runs_digest = digest(src, runs_query, 6, false);
  report.traces_digest = traces_digest(src, &source_bytes);
  const std::string runs_back = digest(dst, runs_query, 6, false);
  const std::string traces_back = traces_digest(dst, &target_bytes);
  if (runs_back != report.runs_digest) throw StoreError("the runs read back from PostgreSQL differ from SQLite's");
  if (traces_back != report.traces_digest || target_bytes != source_bytes)
    throw StoreError("the traces read back from PostgreSQL differ from SQLite's");
  report.trace_bytes = source_bytes;
  tx.commit();
  src.exec_quietly("COMMIT");
  return report;
}

}  // namespace maglev::server
