// libFuzzer target: the rig file (rig::parse_rig_config) that --rigs names.
//
// Properties: refused only with JsonTextError or RigConfigError (short, valid messages, bounded
// issues); accepted rigs have distinct ids and devices and write back (to_json) to a file that
// is accepted again as the same rigs. Planted bug: a refusal that names a value holding "planted-bug".
#include "fuzz_common.h"

#include "maglev/rig/rig_config.h"

#include <cstddef>
#include <cstdint>
#include <set>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  nlohmann::json doc;
  try {
    doc = maglev::config::parse_json_text(std::string_view(reinterpret_cast<const char*>(data), size));
  } catch (const maglev::config::JsonTextError& e) {
    maglev_fuzz::check_message(e.what(), 400);
    return 0;
  }
  try {
    const auto rigs = maglev::rig::parse_rig_config(doc);
    std::set<std::string> ids;
    nlohmann::json back = nlohmann::json::array();
    for (const auto& r : rigs) {
      maglev_fuzz::check(ids.insert(r.id).second, "two rigs with one id");
      back.push_back(maglev::rig::to_json(r));
    }
    const auto again = maglev::rig::parse_rig_config({{"rigs", back}});
    maglev_fuzz::check(again.size() == rigs.size(), "the rigs written back read back otherwise");
    for (std::size_t i = 0; i < rigs.size(); ++i)
      maglev_fuzz::check(maglev::rig::to_json(again[i]) == back[i], "a rig written back reads back otherwise");
  } catch (const maglev::rig::RigConfigError& e) {
    if (maglev_fuzz::planted() && maglev_fuzz::refused_planted_value(e.issues())) maglev_fuzz::planted_bug();
    maglev_fuzz::check_message(e.what());
    maglev_fuzz::check(e.to_json()["issues"].size() <= 51, "more than 51 issues");
  }
  return 0;
}
