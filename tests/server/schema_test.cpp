// The two dialects' migrations (migrations/NNNN_*.sql and migrations/postgresql/NNNN_*.sql) end
// in equivalent schemas: the same tables, columns (name, type family, NOT NULL, default),
// primary keys, unique constraints, indexes (columns, unique, partial) and foreign keys (with
// their ON DELETE), read back from each engine's catalog after the migrations ran. CHECK
// constraints are not compared (their text differs by dialect). Also: the same numbers and
// titles in both folders, and the PostgreSQL store's own refusals (a newer schema, backup).
#include "postgres.h"  // server/lib (white box)
#include "postgresql.h"
#include "sql_migrations.h"
#include "sqlite.h"
#include "test_paths.h"

#include "maglev/server/store.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <functional>
#include <unistd.h>
#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <set>
#include <string>
#include <thread>
#include <vector>

using namespace maglev::server;
namespace fs = std::filesystem;

namespace {

fs::path migrations_dir() {
  if (const char* env = std::getenv("MAGLEV_MIGRATIONS"); env != nullptr && *env != '\0') return env;
  return fs::path(MAGLEV_SOURCE_DIR) / "migrations";
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

std::string family(const std::string& declared) {
  const std::string t = lower(declared);
  if (t == "integer" || t == "bigint") return "integer";
  if (t == "real" || t == "double precision") return "real";
  if (t == "text") return "text";
  if (t == "blob" || t == "bytea") return "blob";
  return "unknown type '" + declared + "'";
}

std::string on_delete(const std::string& action) {
  const std::string a = lower(action);
  if (a == "c" || a == "cascade") return "cascade";
  if (a == "n" || a == "set null") return "set null";
  if (a == "r" || a == "restrict") return "restrict";
  if (a == "d" || a == "set default") return "set default";
  return "no action";
}

// A PostgreSQL default in SQLite's spelling: 'running'::text -> 'running'.
std::string plain_default(std::string d) {
  for (const char* cast : {"::text", "::bigint", "::integer", "::double precision"}) {
    if (const auto at = d.find(cast); at != std::string::npos) d.erase(at);
  }
  return d;
}

std::string joined(const std::vector<std::string>& parts) {
  std::string out;
  for (const auto& p : parts) out += (out.empty() ? "" : ", ") + p;
  return out;
}

using Schema = std::set<std::string>;

Schema sqlite_schema(sqlite::Database& db) {
  Schema out;
  const auto tables = db.all("SELECT name FROM sqlite_schema WHERE type = 'table' AND name NOT LIKE 'sqlite_%' ORDER BY name",
                             [](const sql::Row& r) { return r.text(0); });
  for (const auto& t : tables) {
    out.insert("table " + t);
    std::vector<std::pair<std::int64_t, std::string>> pk;
    db.prepare("SELECT name, type, \"notnull\", dflt_value, pk FROM pragma_table_info(?)").bind(1, t).each([&](const sql::Row& r) {
      const bool is_pk = r.int64(4) > 0;
      if (is_pk) pk.emplace_back(r.int64(4), lower(r.text(0)));
      out.insert("column " + t + "." + lower(r.text(0)) + " " + family(r.text(1)) +
                 (r.int64(2) != 0 || is_pk ? " not null" : "") + (r.is_null(3) ? "" : " default " + r.text(3)));
    });
    std::sort(pk.begin(), pk.end());
    std::vector<std::string> pk_columns;
    for (const auto& [n, c] : pk) pk_columns.push_back(c);
    if (!pk_columns.empty()) out.insert("primary key " + t + " (" + joined(pk_columns) + ")");
    const auto indexes = db.prepare("SELECT name, \"unique\", origin, partial FROM pragma_index_list(?)").bind(1, t).all(
        [](const sql::Row& r) { return std::make_tuple(r.text(0), r.int64(1) != 0, r.text(2), r.int64(3) != 0); });
    for (const auto& [name, unique, origin, partial] : indexes) {
      std::vector<std::string> columns = db.prepare("SELECT name FROM pragma_index_info(?) ORDER BY seqno")
                                             .bind(1, name)
                                             .all([](const sql::Row& r) { return lower(r.text(0)); });
      if (origin == "pk") continue;  // the primary key, above
      if (origin == "u") out.insert("unique " + t + " (" + joined(columns) + ")");
      else out.insert("index " + name + " on " + t + " (" + joined(columns) + ")" + (unique ? " unique" : "") + (partial ? " partial" : ""));
    }
    db.prepare("SELECT \"table\", \"from\", \"to\", on_delete FROM pragma_foreign_key_list(?) ORDER BY id, seq")
        .bind(1, t)
        .each([&](const sql::Row& r) {
          out.insert("foreign key " + t + " (" + lower(r.text(1)) + ") -> " + r.text(0) + " (" + lower(r.text(2)) + ") on delete " +
                     on_delete(r.text(3)));
        });
  }
  return out;
}

Schema postgresql_schema(postgres::Database& db) {
  Schema out;
  const auto tables = db.all(
      "SELECT table_name FROM information_schema.tables WHERE table_schema = 'public' AND table_type = 'BASE TABLE' "
      "AND table_name <> 'maglev_schema' ORDER BY table_name",
      [](const sql::Row& r) { return r.text(0); });
  for (const auto& t : tables) {
    out.insert("table " + t);
    db.each("SELECT column_name, data_type, is_nullable, column_default, is_identity FROM information_schema.columns "
            "WHERE table_schema = 'public' AND table_name = ?",
            t, [&](const sql::Row& r) {
              const bool has_default = !r.is_null(3) && r.text(4) != "YES";
              out.insert("column " + t + "." + r.text(0) + " " + family(r.text(1)) + (r.text(2) == "NO" ? " not null" : "") +
                         (has_default ? " default " + plain_default(r.text(3)) : ""));
            });
    // Constraints: p(rimary key), u(nique), f(oreign key) with their columns in order.
    db.each("SELECT c.contype, c.confdeltype, ft.relname, "
            "(SELECT string_agg(a.attname, ', ' ORDER BY k.n) FROM unnest(c.conkey) WITH ORDINALITY k(attnum, n) "
            " JOIN pg_attribute a ON a.attrelid = c.conrelid AND a.attnum = k.attnum), "
            "(SELECT string_agg(a.attname, ', ' ORDER BY k.n) FROM unnest(c.confkey) WITH ORDINALITY k(attnum, n) "
            " JOIN pg_attribute a ON a.attrelid = c.confrelid AND a.attnum = k.attnum) "
            "FROM pg_constraint c JOIN pg_class tt ON tt.oid = c.conrelid LEFT JOIN pg_class ft ON ft.oid = c.confrelid "
            "WHERE tt.relname = ? AND c.contype IN ('p', 'u', 'f')",
            t, [&](const sql::Row& r) {
              const std::string kind = r.text(0);
              if (kind == "p") out.insert("primary key " + t + " (" + r.text(3) + ")");
              if (kind == "u") out.insert("unique " + t + " (" + r.text(3) + ")");
              if (kind == "f")
                out.insert("foreign key " + t + " (" + r.text(3) + ") -> " + r.text(2) + " (" + r.text(4) + ") on delete " +
                           on_delete(r.text(1)));
            });
    // Indexes that no constraint made.
    db.each("SELECT i.relname, x.indisunique, x.indpred IS NOT NULL, "
            "(SELECT string_agg(a.attname, ', ' ORDER BY k.n) FROM unnest(x.indkey::int2[]) WITH ORDINALITY k(attnum, n) "
            " JOIN pg_attribute a ON a.attrelid = x.indrelid AND a.attnum = k.attnum) "
            "FROM pg_index x JOIN pg_class i ON i.oid = x.indexrelid JOIN pg_class tt ON tt.oid = x.indrelid "
            "WHERE tt.relname = ? AND NOT EXISTS (SELECT 1 FROM pg_constraint c WHERE c.conindid = x.indexrelid)",
            t, [&](const sql::Row& r) {
              out.insert("index " + r.text(0) + " on " + t + " (" + r.text(3) + ")" + (r.int64(1) != 0 ? " unique" : "") +
                         (r.int64(2) != 0 ? " partial" : ""));
            });
  }
  return out;
}

std::string difference(const Schema& a, const Schema& b) {
  std::string out;
  for (const auto& line : a)
    if (!b.count(line)) out += "  " + line + "\n";
  return out.empty() ? "  (nothing)\n" : out;
}

TEST(Schema, BothDialectsHaveTheSameMigrationNumbersAndTitles) {
  const auto sqlite_files = sql::list_migrations(sql::migrations_of(migrations_dir(), sql::Dialect::sqlite));
  const auto pg_files = sql::list_migrations(sql::migrations_of(migrations_dir(), sql::Dialect::postgresql));
  ASSERT_EQ(sqlite_files.size(), pg_files.size());
  for (std::size_t i = 0; i < sqlite_files.size(); ++i)
    EXPECT_EQ(sqlite_files[i].path.filename(), pg_files[i].path.filename());
  EXPECT_EQ(latest_migration(migrations_dir()), static_cast<int>(pg_files.size()));
}

TEST(Schema, BothEnginesEndWithEquivalentSchemas) {
  const fs::path dir = fs::temp_directory_path() / ("maglev-schema-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  open_sqlite_store(dir / "lab.sqlite", migrations_dir());
  lab_test::PostgresDatabase pg;
  auto store = open_postgresql_store(pg.url(), migrations_dir());
  EXPECT_EQ(store->schema_version(), latest_migration(migrations_dir()));

  sqlite::Database lite((dir / "lab.sqlite").string(), SQLITE_OPEN_READONLY);
  postgres::Database post(pg.url());
  const Schema a = sqlite_schema(lite), b = postgresql_schema(post);
  EXPECT_GT(a.size(), 100u);  // the comparison saw the schema, not an empty catalog
  EXPECT_EQ(a, b) << "only in SQLite:\n" << difference(a, b) << "only in PostgreSQL:\n" << difference(b, a);
  fs::remove_all(dir);
}

TEST(PostgresStore, ServersStartingAtOnceMigrateOnceAndANewerSchemaIsRefused) {
  lab_test::PostgresDatabase pg;
  std::vector<std::thread> servers;
  std::atomic<int> failures{0};
  for (int i = 0; i < 4; ++i) {
    servers.emplace_back([&] {
      try {
        open_postgresql_store(pg.url(), migrations_dir());
      } catch (const std::exception& e) {
        ADD_FAILURE() << e.what();
        ++failures;
      }
    });
  }
  for (auto& s : servers) s.join();
  EXPECT_EQ(failures, 0);
  const int latest = latest_migration(migrations_dir());
  EXPECT_EQ(open_postgresql_store(pg.url(), migrations_dir())->schema_version(), latest);
  {
    postgres::Database db(pg.url());
    db.exec("UPDATE maglev_schema SET version = " + std::to_string(latest + 3), "newer");
  }
  try {
    open_store(pg.url(), migrations_dir());
    ADD_FAILURE() << "a newer schema was opened";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("is newer than this maglev-lab"), std::string::npos) << e.what();
  }
}

TEST(PostgresStore, BackupAndTheIntegrityCheckPointToPgDumpAndThePasswordStaysOut) {
  lab_test::PostgresDatabase pg;
  auto store = open_store(pg.url(), migrations_dir());
  for (const auto& call : {std::function<void()>([&] { store->backup_to("/tmp/never.sqlite"); }),
                           std::function<void()>([&] { store->integrity_check(); })}) {
    try {
      call();
      ADD_FAILURE() << "no refusal";
    } catch (const StoreError& e) {
      EXPECT_NE(std::string(e.what()).find("pg_dump"), std::string::npos) << e.what();
    }
  }
  EXPECT_FALSE(fs::exists("/tmp/never.sqlite"));
  // A URL with a password: the password never reaches a message.
  std::string url = pg.url();
  url.replace(url.find("maglev@"), 7, "maglev:hunter2@");
  url.replace(url.rfind('/') + 1, std::string::npos, "no_such_database");
  try {
    open_store(url, migrations_dir());
    ADD_FAILURE() << "opened a missing database";
  } catch (const StoreError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.find("hunter2"), std::string::npos) << m;
    EXPECT_NE(m.find("maglev:***@"), std::string::npos) << m;
    EXPECT_NE(m.find("no_such_database"), std::string::npos) << m;
  }
  EXPECT_EQ(describe_database(url).find("hunter2"), std::string::npos);
}

}  // namespace
