// maglev-lab stations ...: the lab's rig stations (docs/rig-station.md) from the command line of
// the machine that holds the database: register one (its token printed once; only its hash is
// kept), list them, revoke one. The same checks as the admin API (POST /api/admin/stations).
#include "commands.h"

#include "maglev/server/auth.h"
#include "maglev/server/options.h"
#include "maglev/server/station_store.h"
#include "maglev/server/store.h"
#include "maglev/server/wall_clock.h"

#include <iostream>
#include <string>
#include <vector>

namespace maglev::cli {

namespace {

constexpr const char* kUsage =
    "usage: maglev-lab stations add NAME\n"
    "       maglev-lab stations list\n"
    "       maglev-lab stations revoke NAME\n"
    "  (with the serve options --database and --migrations)\n"
    "  NAME: 1 to 40 of a-z, 0-9 and '-' (the first part of its rigs' addresses). add prints the\n"
    "  station's token once: give it to the station's machine; only its hash is kept.\n";

}  // namespace

int stations(int argc, char** argv) {
  using namespace maglev::server;
  for (int i = 2; i < argc; ++i)
    if (std::string(argv[i]) == "--help" || std::string(argv[i]) == "-h") {
      std::cout << kUsage;
      return 0;
    }
  CommandArgs parsed;
  if (const std::string why = split_command_args(argc, argv, {}, parsed); !why.empty()) {
    std::cerr << "maglev-lab stations: " << why << "\n" << kUsage;
    return 2;
  }
  const auto& words = parsed.words;
  if (words.empty()) {
    std::cerr << kUsage;
    return 2;
  }
  const auto loaded = command_options(parsed.options, "stations");
  if (!loaded) return 2;
  const ServerOptions& options = *loaded;
  try {
    auto store = open_store(options.database, options.migrations);
    StationStore& stations = store->stations();
    if (words[0] == "add" && words.size() == 2) {
      if (const std::string why = check_station_name(words[1]); !why.empty()) {
        std::cerr << "maglev-lab stations: the name '" << words[1] << "' " << why << "\n";
        return 2;
      }
      const std::string token = "mls_" + new_token();
      stations.create_station(words[1], token_hash(token), server::unix_ms());
      std::cout << "registered station " << words[1] << "; its token (shown this once):\n" << token << "\n";
      return 0;
    }
    if (words[0] == "list" && words.size() == 1) {
      for (const auto& s : stations.list_stations())
        std::cout << s.id << "\t" << s.name << "\t" << (s.revoked_at_ms ? "revoked" : "registered") << "\n";
      return 0;
    }
    if (words[0] == "revoke" && words.size() == 2) {
      for (const auto& s : stations.list_stations())
        if (s.name == words[1] && !s.revoked_at_ms && stations.revoke_station(s.id, server::unix_ms())) {
          std::cout << "revoked station " << s.name << ": its token no longer works\n";
          return 0;
        }
      std::cerr << "maglev-lab stations: no live station " << words[1] << " (see stations list)\n";
      return 1;
    }
    std::cerr << kUsage;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "maglev-lab stations: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace maglev::cli
