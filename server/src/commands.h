// The subcommands of maglev-lab (one function each, returning the exit status).
#pragma once

#include <nlohmann/json.hpp>

#include <string>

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
int healthcheck(int argc, char** argv);

}  // namespace maglev::cli
