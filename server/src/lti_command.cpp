// maglev-lab lti ...: the LTI 1.3 platforms (LMSs) of the lab, and its signing keys, from the
// command line of the machine that holds the database (docs/lti.md). The same checks as the
// admin API (POST /api/admin/lti/platforms).
#include "commands.h"

#include "maglev/server/lti.h"
#include "maglev/server/lti_store.h"
#include "maglev/server/options.h"
#include "maglev/server/store.h"
#include "maglev/server/wall_clock.h"

#include <algorithm>
#include <iostream>
#include <map>
#include <string>
#include <vector>

namespace maglev::cli {

namespace {

constexpr const char* kUsage =
    "usage: maglev-lab lti add-platform --name NAME --issuer URL --client-id ID --auth-endpoint URL\n"
    "                                   --token-endpoint URL --jwks-url URL --deployment-id ID [--deployment-id ID ...]\n"
    "       maglev-lab lti list-platforms\n"
    "       maglev-lab lti remove-platform ID\n"
    "       maglev-lab lti rotate-key\n"
    "  (with the serve options --database, --migrations, --lti-key-lead-s, --lti-insecure-platform-hosts)\n"
    "  The values come from the LMS's registration of the tool (docs/lti.md gives them for Moodle, Canvas\n"
    "  and Brightspace). A new key is published at once and signs after lti_key_lead_s.\n";

}  // namespace

int lti(int argc, char** argv) {
  using namespace maglev::server;
  const std::vector<std::string> own = {"--name",           "--issuer",   "--client-id",    "--auth-endpoint",
                                        "--token-endpoint", "--jwks-url", "--deployment-id"};
  for (int i = 2; i < argc; ++i)
    if (std::string(argv[i]) == "--help" || std::string(argv[i]) == "-h") {
      std::cout << kUsage;
      return 0;
    }
  CommandArgs parsed;
  if (const std::string why = split_command_args(argc, argv, own, parsed); !why.empty()) {
    std::cerr << "maglev-lab lti: " << why << "\n" << kUsage;
    return 2;
  }
  const std::vector<std::string>& words = parsed.words;
  const std::vector<std::string>& option_args = parsed.options;
  auto& flags = parsed.flags;
  if (words.empty()) {
    std::cerr << kUsage;
    return 2;
  }
  const auto loaded = command_options(option_args, "lti");
  if (!loaded) return 2;
  const ServerOptions& options = *loaded;
  try {
    auto store = open_store(options.database, options.migrations);
    LtiStore& lti = store->lti();
    if (words[0] == "add-platform" && words.size() == 1) {
      auto one = [&](const char* f) -> std::string {
        auto it = flags.find(f);
        if (it == flags.end() || it->second.size() != 1) throw LtiError(std::string(f) + " is needed once");
        return it->second.front();
      };
      LtiPlatform p;
      p.name = one("--name");
      p.issuer = one("--issuer");
      p.client_id = one("--client-id");
      p.auth_endpoint = one("--auth-endpoint");
      p.token_endpoint = one("--token-endpoint");
      p.jwks_url = one("--jwks-url");
      p.deployment_ids = flags["--deployment-id"];
      p.created_at_ms = server::unix_ms();
      LtiTool(*store, options, nullptr).check_platform(p);
      const auto id = lti.create_platform(p);
      std::cout << "registered platform " << id << " (" << p.name << ", issuer " << p.issuer << ")\n";
      return 0;
    }
    if (words[0] == "list-platforms" && words.size() == 1) {
      for (const auto& p : lti.list_platforms()) {
        std::cout << p.id << "\t" << p.name << "\t" << p.issuer << "\t" << p.client_id << "\tdeployments:";
        for (const auto& d : p.deployment_ids) std::cout << " " << d;
        std::cout << "\n";
      }
      return 0;
    }
    if (words[0] == "remove-platform" && words.size() == 2) {
      std::int64_t id = 0;
      try {
        id = std::stoll(words[1]);
      } catch (const std::exception&) {
        std::cerr << "maglev-lab lti: '" << words[1] << "' is not a platform id (see lti list-platforms)\n";
        return 2;
      }
      if (!lti.delete_platform(id)) {
        std::cerr << "maglev-lab lti: no platform " << id << "\n";
        return 1;
      }
      std::cout << "removed platform " << id << "\n";
      return 0;
    }
    if (words[0] == "rotate-key" && words.size() == 1) {
      const auto now = server::unix_ms();
      ToolKeys keys(lti, std::chrono::seconds(static_cast<long>(options.lti_key_lead_s)));
      keys.signing_key(now);   // the current key exists before the new one
      const std::string kid = keys.rotate(now);
      std::cout << "new key " << kid << ": published now, signs in " << options.lti_key_lead_s << " s\n";
      return 0;
    }
    std::cerr << kUsage;
    return 2;
  } catch (const LtiError& e) {
    std::cerr << "maglev-lab lti: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "maglev-lab lti: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace maglev::cli
