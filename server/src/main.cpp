// maglev-lab: the command line of the lab. Subcommands arrive with their issues; today:
//   maglev-lab design DOC.json     linearization, poles and gains of a design document
//   maglev-lab serve / users     the lab server and its account commands
//   maglev-lab backup / healthcheck    online database backup; the container's health probe
//   maglev-lab version
#include "commands.h"
#include "maglev/control/version.h"

#include "maglev/config/design.h"
#include "maglev/config/experiment.h"
#include "maglev/config/json_text.h"

#include <cstdio>
#include <fstream>
#include <sstream>
#include <iostream>
#include <string>

namespace maglev::cli {
namespace {

constexpr const char* kUsage =
    "usage: maglev-lab <command> [arguments]\n"
    "\n"
    "commands:\n"
    "  simulate DOC.json [--trace FILE.csv] [--max-duration S]\n"
    "                    run an experiment document on the simulated rig; prints the expanded\n"
    "                    document, the metrics and the event counts as JSON; writes the trace.\n"
    "                    Runs longer than --max-duration (default 3600 s simulated) are refused.\n"
    "  presets           every preset with its parameters, units, ranges and paper designs\n"
    "  replicate [--examples DIR] [--markdown]\n"
    "                    run the papers' experiments and print them beside the papers' figures\n"
    "  identify DOC.json run an identification experiment on the simulated rig and fit the model\n"
    "  design DOC.json   linearize a preset (or a given system) and compute the requested\n"
    "                    designs (lqr, dlqr, place, observer, reduced-observer); prints JSON.\n"
    "                    DOC.json may be - for standard input. See docs/cli.md.\n"
    "  serve [--option value ...]\n"
    "                    run the lab server (HTTP, WebSocket, SQLite or PostgreSQL); serve --help lists options\n"
    "  users list | create NAME ROLE | reset-password NAME\n"
    "                    the administrator's account commands (same --database as serve)\n"
    "  backup --database SRC --output DEST\n"
    "                    online backup of the database into the new file DEST (SQLite's backup\n"
    "                    API) while a server keeps writing; refuses a DEST that exists\n"
    "  migrate-store --from SQLITE_FILE --to postgresql://...\n"
    "                    move a stopped lab from SQLite to PostgreSQL, verified (docs/scale-out.md)\n"
    "  lti add-platform ... | list-platforms | remove-platform ID | rotate-key\n"
    "                    the LMSs (LTI 1.3 platforms) of the lab and its signing keys (docs/lti.md)\n"
    "  stations add NAME | list | revoke NAME\n"
    "                    the rig stations of the lab and their tokens (docs/rig-station.md)\n"
    "  rig-station --server URL [--token-file PATH] [--rigs FILE]\n"
    "                    the process beside the rigs: its outbound link to the lab server\n"
    "  healthcheck [--port N]\n"
    "                    exit 0 when the server (serve options or MAGLEV_*) answers /healthz\n"
    "  version           print the version\n"
    "  help              this text\n";

}  // namespace

// Reads and parses a JSON file; prints a clear error and returns false on failure.
bool read_json(const std::string& path, nlohmann::json& out) {
  std::ifstream file;
  std::istream* in = &std::cin;
  if (path != "-") {
    file.open(path);
    if (!file) {
      std::cerr << "maglev-lab: cannot open '" << path << "'\n";
      return false;
    }
    in = &file;
  }
  try {
    std::stringstream text;
    text << in->rdbuf();
    out = maglev::config::parse_json_text(text.str());
  } catch (const maglev::config::JsonTextError& e) {
    std::cerr << "maglev-lab: '" << path << "' is not valid JSON: " << e.what() << "\n";
    return false;
  }
  return true;
}

int design(int argc, char** argv) {
  if (argc != 3) {
    std::cerr << "usage: maglev-lab design DOC.json\n";
    return 2;
  }
  nlohmann::json doc;
  if (!read_json(argv[2], doc)) return 2;
  try {
    std::cout << maglev::config::run_design(doc).dump(2) << "\n";
    return 0;
  } catch (const maglev::config::ConfigError& e) {
    std::cerr << e.to_json().dump(2) << "\n";
    return 1;
  }
}

}  // namespace maglev::cli

int main(int argc, char** argv) {
  using namespace maglev::cli;
  const std::string cmd = argc > 1 ? argv[1] : "help";
  if (cmd == "design") return design(argc, argv);
  if (cmd == "simulate") return simulate(argc, argv);
  if (cmd == "presets") return presets(argc, argv);
  if (cmd == "replicate") return replicate(argc, argv);
  if (cmd == "identify") return identify(argc, argv);
  if (cmd == "serve") return serve(argc, argv);
  if (cmd == "users") return users(argc, argv);
  if (cmd == "backup") return backup(argc, argv);
  if (cmd == "migrate-store") return migrate_store(argc, argv);
  if (cmd == "healthcheck") return healthcheck(argc, argv);
  if (cmd == "lti") return lti(argc, argv);
  if (cmd == "stations") return stations(argc, argv);
  if (cmd == "rig-station") return rig_station(argc, argv);
  if (cmd == "version" || cmd == "--version") {
    std::cout << "maglev-lab " << maglev::software_version() << "\n";
    return 0;
  }
  if (cmd == "help" || cmd == "--help" || cmd == "-h") {
    std::cout << kUsage;
    return 0;
  }
  std::cerr << "maglev-lab: unknown command '" << cmd << "'\n" << kUsage;
  return 2;
}
