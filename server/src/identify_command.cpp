// `maglev-lab identify DOC.json`: run an identification document (docs/identification.md) on
// the simulated rig and print the measured points and the fitted model as JSON.
#include "commands.h"
#include "maglev/control/version.h"

#include "maglev/config/experiment.h"
#include "maglev/sim/identification.h"

#include <exception>
#include <iostream>

namespace maglev::cli {

using nlohmann::json;

int identify(int argc, char** argv) {
  constexpr const char* kUsage = "usage: maglev-lab identify DOC.json   (DOC.json may be - for standard input)\n";
  std::string doc_path;
  for (int k = 2; k < argc; ++k) {
    const std::string a = argv[k];
    if (doc_path.empty() && (a == "-" || a.rfind("--", 0) != 0)) {
      doc_path = a;
    } else {
      std::cerr << kUsage;
      return 2;
    }
  }
  if (doc_path.empty()) {
    std::cerr << kUsage;
    return 2;
  }
  json doc;
  if (!read_json(doc_path, doc)) return 2;
  try {
    json result = sim::run_identification(doc);
    json out = {{"software_version", maglev::software_version()}};
    for (auto it = result.begin(); it != result.end(); ++it) out[it.key()] = it.value();
    std::cout << out.dump(2) << "\n";
    return 0;
  } catch (const config::ConfigError& e) {
    std::cerr << e.to_json().dump(2) << "\n";
    return 1;
  } catch (const std::exception& e) {   // the simulation failed (e.g. a SUNDIALS error)
    std::cerr << json{{"error", std::string("identification failed: ") + e.what()}}.dump(2) << "\n";
    return 1;
  }
}

}  // namespace maglev::cli
