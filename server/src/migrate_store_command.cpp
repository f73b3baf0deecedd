// maglev-lab migrate-store --from data/lab.sqlite --to postgresql://...: moves a lab from SQLite
// to PostgreSQL (docs/scale-out.md), verified by the row count of every table and by digests of
// the runs and traces read back from both sides (store_migration.h). The lab is stopped first.
#include "commands.h"

#include "maglev/server/store.h"
#include "maglev/server/store_migration.h"

#include <iostream>
#include <string>

namespace maglev::cli {

namespace {

constexpr const char* kUsage =
    "usage: maglev-lab migrate-store --from SQLITE_FILE --to postgresql://user[:password]@host[:port]/db\n"
    "  [--migrations DIR]\n"
    "  copies every table of the SQLite lab into the empty PostgreSQL database (created beforehand,\n"
    "  migrated here), in one transaction, and checks the row counts and the digests of the runs and\n"
    "  traces on both sides before committing. Stop the lab first. Exit status 0 when the copy is\n"
    "  committed and verified, 1 when it failed (nothing committed), 2 for a usage error.\n";

}  // namespace

int migrate_store(int argc, char** argv) {
  using namespace maglev::server;
  for (int i = 2; i < argc; ++i)
    if (std::string(argv[i]) == "--help" || std::string(argv[i]) == "-h") {
      std::cout << kUsage;
      return 0;
    }
  CommandArgs parsed;
  if (const std::string why = split_command_args(argc, argv, {"--from", "--to"}, parsed); !why.empty()) {
    std::cerr << "maglev-lab migrate-store: " << why << "\n" << kUsage;
    return 2;
  }
  if (!parsed.words.empty() || parsed.flags["--from"].size() != 1 || parsed.flags["--to"].size() != 1) {
    std::cerr << "maglev-lab migrate-store: --from and --to are needed, once each\n" << kUsage;
    return 2;
  }
  const auto loaded = command_options(parsed.options, "migrate-store");
  if (!loaded) return 2;
  const std::string from = parsed.flags["--from"][0], to = parsed.flags["--to"][0];
  if (!is_postgresql_url(to)) {
    std::cerr << "maglev-lab migrate-store: --to " << describe_database(to) << " is not a postgresql:// URL\n";
    return 2;
  }
  try {
    const auto report = server::migrate_store(from, to, loaded->migrations, [](const std::string& line) {
      std::cout << "  " << line << "\n";
    });
    std::cout << "migrated '" << from << "' to " << describe_database(to) << " (schema " << report.schema_version
              << "): " << report.tables.size() << " tables, " << report.trace_bytes << " bytes of traces\n"
              << "  runs digest   " << report.runs_digest << " (equal on both sides)\n"
              << "  traces digest " << report.traces_digest << " (equal on both sides)\n";
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "maglev-lab migrate-store: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace maglev::cli
