// The subcommands of maglev-lab (one function each, returning the exit status).
#pragma once

#include "maglev/server/options.h"

#include <nlohmann/json.hpp>

#include <map>
#include <optional>
#include <string>
#include <vector>

namespace maglev::cli {

// Reads and parses a JSON file ("-" for standard input); prints a clear error and returns false.
bool read_json(const std::string& path, nlohmann::json& out);

int design(int argc, char** argv);
int simulate(int argc, char** argv);
int presets(int argc, char** argv);
int replicate(int argc, char** argv);
int identify(int argc, char** argv);
int serve(int argc, char** argv);
int users(int argc, char** argv);
int backup(int argc, char** argv);
int migrate_store(int argc, char** argv);
int healthcheck(int argc, char** argv);
int lti(int argc, char** argv);
int stations(int argc, char** argv);
int rig_station(int argc, char** argv);

// The process's environment (the MAGLEV_* settings of the options).
std::map<std::string, std::string> environment();
// The serve options of a subcommand (its --database, --migrations, ... and MAGLEV_*), or nullopt
// after printing why they are refused ("maglev-lab COMMAND: ...").
std::optional<server::ServerOptions> command_options(const std::vector<std::string>& option_args, const char* command);

// The arguments of a subcommand after argv[1]: words (list, create NAME ...), the serve options
// (--name value or --name=value, for parse_server_options), and the command's own flags (each
// --flag value, repeatable) named in `own`. Returns "" or what is wrong (an own flag without
// its value).
struct CommandArgs {
  std::vector<std::string> words, options;
  std::map<std::string, std::vector<std::string>> flags;
};
std::string split_command_args(int argc, char** argv, const std::vector<std::string>& own, CommandArgs& out);

}  // namespace maglev::cli
