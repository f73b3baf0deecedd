// maglev-lab serve: the lab server; maglev-lab users: the administrator's account commands.
#include "commands.h"
#include "maglev/server/wall_clock.h"

#include "maglev/server/auth.h"
#include "maglev/server/options.h"
#include "maglev/server/server.h"

#include <algorithm>
#include <chrono>
#include <iostream>
#include <map>

extern char** environ;

namespace maglev::cli {

std::map<std::string, std::string> environment() {
  std::map<std::string, std::string> env;
  for (char** e = environ; e && *e; ++e) {
    std::string kv(*e);
    const auto eq = kv.find('=');
    if (eq != std::string::npos) env[kv.substr(0, eq)] = kv.substr(eq + 1);
  }
  return env;
}

std::optional<server::ServerOptions> command_options(const std::vector<std::string>& option_args, const char* command) {
  try {
    bool help = false;
    return server::parse_server_options(option_args, environment(), &help);
  } catch (const server::OptionsError& e) {
    std::cerr << "maglev-lab " << command << ": " << e.what() << "\n";
    return std::nullopt;
  }
}

int serve(int argc, char** argv) {
  using namespace maglev::server;
  std::vector<std::string> args(argv + 2, argv + argc);
  bool help = false;
  ServerOptions options;
  try {
    options = parse_server_options(args, environment(), &help);
  } catch (const OptionsError& e) {
    std::cerr << "maglev-lab serve: " << e.what() << "\n";
    return 2;
  }
  if (help) {
    std::cout << options_help();
    return 0;
  }
  try {
    LabServer server(options, [](const std::string& line) { std::cout << "maglev-lab: " << line << std::endl; });
    std::cout << "maglev-lab: serving http://" << options.address << ":" << server.port() << " (database "
              << describe_database(options.database) << ", web root " << options.web_root << ")" << std::endl;
    server.run(true);
    std::cout << "maglev-lab: stopping; live sessions are stored as stopped" << std::endl;
  } catch (const std::exception& e) {
    std::cerr << "maglev-lab serve: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

// maglev-lab users list | create NAME ROLE | reset-password NAME   [--database F] [--migrations D]
std::string split_command_args(int argc, char** argv, const std::vector<std::string>& own, CommandArgs& out) {
  for (int i = 2; i < argc; ++i) {
    std::string a = argv[i];
    if (std::find(own.begin(), own.end(), a) != own.end()) {
      if (i + 1 >= argc) return a + " needs a value";
      out.flags[a].push_back(argv[++i]);
    } else if (a.rfind("--", 0) == 0) {
      out.options.push_back(a);
      if (a.find('=') == std::string::npos && i + 1 < argc) out.options.push_back(argv[++i]);
    } else {
      out.words.push_back(a);
    }
  }
  return "";
}

int users(int argc, char** argv) {
  using namespace maglev::server;
  CommandArgs parsed;
  split_command_args(argc, argv, {}, parsed);
  const std::vector<std::string>& words = parsed.words;
  const std::vector<std::string>& option_args = parsed.options;
  const char* usage =
      "usage: maglev-lab users list\n"
      "       maglev-lab users create NAME student|instructor|admin\n"
      "       maglev-lab users reset-password NAME\n"
      "  (with the serve options --database, --migrations, --password-cost; a new password is\n"
      "   printed once; MAGLEV_PASSWORD in the environment sets it instead)\n";
  if (words.empty()) {
    std::cerr << usage;
    return 2;
  }
  const auto loaded = command_options(option_args, "users");
  if (!loaded) return 2;
  const ServerOptions& options = *loaded;
  try {
    auto store = open_store(options.database, options.migrations);
    const auto env = environment();
    auto password = [&] {
      auto it = env.find("MAGLEV_PASSWORD");
      return it != env.end() ? it->second : random_password();
    };
    if (words[0] == "list" && words.size() == 1) {
      for (const auto& u : store->list_users()) std::cout << u.id << "\t" << u.username << "\t" << to_string(u.role) << "\n";
      return 0;
    }
    if (words[0] == "create" && words.size() == 3) {
      if (auto e = check_username_rules(words[1]); !e.empty()) {
        std::cerr << "maglev-lab users: user name '" << words[1] << "' " << e << "\n";
        return 2;
      }
      auto role = parse_role(words[2]);
      if (!role) {
        std::cerr << "maglev-lab users: role '" << words[2] << "' must be student, instructor or admin\n";
        return 2;
      }
      if (store->find_user(words[1])) {
        std::cerr << "maglev-lab users: user '" << words[1] << "' exists already\n";
        return 1;
      }
      const std::string pw = password();
      if (auto e = check_password_rules(pw); !e.empty()) {
        std::cerr << "maglev-lab users: the password " << e << "\n";
        return 2;
      }
      store->create_user(words[1], *role, hash_password(pw, options.hash_cost()), unix_ms());
      std::cout << "created " << words[2] << " '" << words[1] << "' with password '" << pw << "'\n";
      return 0;
    }
    if (words[0] == "reset-password" && words.size() == 2) {
      auto u = store->find_user(words[1]);
      if (!u) {
        std::cerr << "maglev-lab users: no user '" << words[1] << "'\n";
        return 1;
      }
      const std::string pw = password();
      if (auto e = check_password_rules(pw); !e.empty()) {
        std::cerr << "maglev-lab users: the password " << e << "\n";
        return 2;
      }
      store->set_password_hash(u->id, hash_password(pw, options.hash_cost()));
      std::cout << "new password for '" << words[1] << "': '" << pw << "'\n";
      return 0;
    }
  } catch (const std::exception& e) {
    std::cerr << "maglev-lab users: " << e.what() << "\n";
    return 1;
  }
  std::cerr << usage;
  return 2;
}

}  // namespace maglev::cli
