// libFuzzer target: the design document of `maglev-lab design` (config::run_design): a plant's
// linearization, poles and gains.
//
// Properties: refused only with JsonTextError or ConfigError (short, valid messages); an answer
// dumps as JSON. Planted bug: a refusal that names a value holding "planted-bug".
#include "fuzz_common.h"

#include "maglev/config/design.h"
#include "maglev/config/experiment.h"

#include <cstddef>
#include <cstdint>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  nlohmann::json doc;
  try {
    doc = maglev::config::parse_json_text(std::string_view(reinterpret_cast<const char*>(data), size));
  } catch (const maglev::config::JsonTextError& e) {
    maglev_fuzz::check_message(e.what(), 400);
    return 0;
  }
  try {
    const auto answer = maglev::config::run_design(doc);
    const std::string text = maglev::config::safe_dump(answer);
    maglev_fuzz::check(nlohmann::json::accept(text), "the design's answer is not JSON");
  } catch (const maglev::config::ConfigError& e) {
    if (maglev_fuzz::planted() && maglev_fuzz::refused_planted_value(e.issues())) maglev_fuzz::planted_bug();
    maglev_fuzz::check_message(e.what());
    maglev_fuzz::check(e.to_json()["issues"].size() <= 51, "more than 51 issues");
  }
  return 0;
}
