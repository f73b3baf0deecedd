// maglev-lab backup --database SRC --output DEST: an online backup of the lab's database while a
// server keeps writing to it (docs/deploy.md, docs/cli.md).
//
// SQLite's backup API copies every page of SRC into DEST.partial, which is renamed to DEST once
// the copy is complete and passes PRAGMA integrity_check. The whole copy is one step
// (sqlite3_backup_step(-1)), so it reads one snapshot of SRC under one read transaction: in WAL
// mode the server's writers do not wait for it, and their commits during the copy are not part
// of it (and cannot restart it, as they would restart a copy made in several steps from another
// process). The source is opened read-only and is never changed; no migration is applied to it.
#include "commands.h"
#include "maglev/server/store.h"

#include <sqlite3.h>

#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <string>
#include <system_error>
#include <thread>
#include <utility>
#include <vector>

namespace maglev::cli {
namespace {

struct Connection {
  sqlite3* db = nullptr;
  Connection() = default;
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;
  ~Connection() { sqlite3_close_v2(db); }
};

std::string errmsg(sqlite3* db, int rc) {
  return db ? std::string(sqlite3_errmsg(db)) : std::string(sqlite3_errstr(rc));
}

// Opens `path` with `flags`; throws a message naming the file on failure.
void open(Connection& c, const std::string& path, int flags, const char* what) {
  const int rc = sqlite3_open_v2(path.c_str(), &c.db, flags, nullptr);
  if (rc != SQLITE_OK) throw std::runtime_error(std::string("cannot open the ") + what + " '" + path + "': " + errmsg(c.db, rc));
  sqlite3_extended_result_codes(c.db, 1);
  sqlite3_busy_timeout(c.db, 5000);
}

// The first column of each row of `sql`, one a line.
std::string query_text(sqlite3* db, const char* sql) {
  sqlite3_stmt* s = nullptr;
  if (sqlite3_prepare_v2(db, sql, -1, &s, nullptr) != SQLITE_OK) throw std::runtime_error(std::string(sqlite3_errmsg(db)));
  std::string out;
  int rc = 0;
  while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
    if (!out.empty()) out += '\n';
    const auto* t = sqlite3_column_text(s, 0);
    out += t ? reinterpret_cast<const char*>(t) : "";
  }
  sqlite3_finalize(s);
  if (rc != SQLITE_DONE) throw std::runtime_error(std::string(sqlite3_errmsg(db)));
  return out;
}

constexpr const char* kUsage =
    "usage: maglev-lab backup --database SRC --output DEST\n"
    "  copies the SQLite database SRC (the lab's data/lab.sqlite, or /data/lab.sqlite in the\n"
    "  container) into the new file DEST with SQLite's online backup API, while a server may keep\n"
    "  writing to SRC. DEST must not exist. MAGLEV_DATABASE sets SRC when --database is absent.\n";

}  // namespace

int backup(int argc, char** argv) {
  std::string source, destination;
  if (const char* env = std::getenv("MAGLEV_DATABASE")) source = env;
  for (int i = 2; i < argc; ++i) {
    std::string a = argv[i], value;
    if (a == "--help" || a == "-h") {
      std::cout << kUsage;
      return 0;
    }
    std::string name = a;
    if (auto eq = a.find('='); a.rfind("--", 0) == 0 && eq != std::string::npos) {
      name = a.substr(0, eq);
      value = a.substr(eq + 1);
    } else if (i + 1 < argc) {
      value = argv[++i];
    } else {
      std::cerr << "maglev-lab backup: " << a << " needs a value\n" << kUsage;
      return 2;
    }
    if (name == "--database") {
      source = value;
    } else if (name == "--output") {
      destination = value;
    } else {
      std::cerr << "maglev-lab backup: unexpected argument '" << a << "'\n" << kUsage;
      return 2;
    }
  }
  if (source.empty() || destination.empty()) {
    std::cerr << "maglev-lab backup: " << (source.empty() ? "--database" : "--output") << " is required\n" << kUsage;
    return 2;
  }
  if (maglev::server::is_postgresql_url(source)) {
    std::cerr << "maglev-lab backup: " << maglev::server::describe_database(source)
              << " is a PostgreSQL database; backup copies an SQLite file. Back PostgreSQL up with pg_dump "
                 "(docs/scale-out.md)\n";
    return 2;
  }
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(destination, ec) || fs::is_symlink(destination, ec)) {
    std::cerr << "maglev-lab backup: '" << destination
              << "' exists already; refusing to overwrite it (choose a new name or remove it first)\n";
    return 1;
  }
  if (!fs::is_regular_file(source, ec)) {
    std::cerr << "maglev-lab backup: no database file '" << source << "'\n";
    return 1;
  }
  const std::string partial = destination + ".partial";
  const auto started = std::chrono::steady_clock::now();
  try {
    if (fs::exists(partial, ec)) fs::remove(partial);
    Connection src, dst;
    open(src, source, SQLITE_OPEN_READONLY, "database");
    open(dst, partial, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, "backup file");
    sqlite3_backup* b = sqlite3_backup_init(dst.db, "main", src.db, "main");
    if (!b) throw std::runtime_error("starting the backup: " + errmsg(dst.db, 0));
    int rc = SQLITE_OK;
    // A writer holding SQLite's locks only briefly (a checkpoint, a rollback-journal commit)
    // makes the step answer BUSY; try again for up to a minute.
    for (int tries = 0; tries < 12000; ++tries) {
      rc = sqlite3_backup_step(b, -1);
      if (rc != SQLITE_BUSY && rc != SQLITE_LOCKED) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    const int pages = sqlite3_backup_pagecount(b);
    const int finish_rc = sqlite3_backup_finish(b);
    if (rc != SQLITE_DONE) throw std::runtime_error("copying the pages: " + std::string(sqlite3_errstr(rc)));
    if (finish_rc != SQLITE_OK) throw std::runtime_error("finishing the backup: " + errmsg(dst.db, finish_rc));
    const std::string integrity = query_text(dst.db, "PRAGMA integrity_check");
    if (integrity != "ok") throw std::runtime_error("the copy fails PRAGMA integrity_check: " + integrity);
    const std::string version = query_text(dst.db, "PRAGMA user_version");
    const std::string runs = query_text(dst.db, "SELECT count(*) FROM sqlite_schema WHERE name = 'runs'") == "1"
                                 ? query_text(dst.db, "SELECT count(*) FROM runs")
                                 : "0";
    sqlite3_close_v2(std::exchange(dst.db, nullptr));
    // A hard link, not a rename: it fails instead of replacing a DEST made meanwhile.
    fs::create_hard_link(partial, destination, ec);
    if (ec == std::errc::file_exists) throw std::runtime_error("'" + destination + "' appeared during the backup");
    if (ec) {  // a file system without hard links
      if (fs::exists(destination)) throw std::runtime_error("'" + destination + "' appeared during the backup");
      fs::rename(partial, destination);
    }
    fs::remove(partial, ec);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    std::cout << "backed up '" << source << "' to '" << destination << "': " << pages << " pages, " << runs
              << " runs, schema version " << version << ", integrity ok, " << seconds << " s\n";
    return 0;
  } catch (const std::exception& e) {
    fs::remove(partial, ec);
    std::cerr << "maglev-lab backup: backing up '" << source << "' to '" << destination << "': " << e.what() << "\n";
    return 1;
  }
}

}  // namespace maglev::cli
