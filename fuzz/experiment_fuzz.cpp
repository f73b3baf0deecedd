// libFuzzer target: the experiment document parser (config::parse_experiment with the simulated
// rig's parse options), as a session, `maglev-lab simulate` and grading read documents.
//
// Properties: bytes that are not JSON within the limits are refused with JsonTextError; a JSON
// value is either refused with ConfigError (a short, valid message and at most 51 issues whose
// answer dumps) or accepted, and then its expanded document is accepted again and expands to
// itself (what a session stores is what a replay reads), the simulated rig and loop build and
// step, and the design views (POST /api/design) answer or refuse with ConfigError. Planted bug: an accepted document whose name holds "planted-bug".
#include "fuzz_common.h"

#include "maglev/config/design_views.h"
#include "maglev/config/experiment.h"
#include "maglev/control/loop.h"
#include "maglev/sim/simulated_rig.h"

#include <cstddef>
#include <cstdint>

using maglev_fuzz::check;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  nlohmann::json doc;
  try {
    doc = maglev::config::parse_json_text(text);
  } catch (const maglev::config::JsonTextError& e) {
    maglev_fuzz::check_message(e.what(), 400);
    return 0;
  }
  auto options = maglev::sim::parse_options();
  options.max_duration_s = 600.0;
  try {
    const auto ex = maglev::config::parse_experiment(doc, options);
    const auto again = maglev::config::parse_experiment(ex.document, options);
    check(again.document == ex.document, "the expanded document does not expand to itself");
    if (maglev_fuzz::planted() && ex.document.contains("name") && ex.document["name"].is_string() &&
        maglev_fuzz::holds_text(ex.document["name"].get<std::string>(), "planted-bug"))
      maglev_fuzz::planted_bug();
    auto plant = maglev::sim::make_simulated_rig(ex);
    maglev::control::Loop loop(*plant, *ex.controller, *ex.reference, ex.duration_s);
    loop.start();
    try {
      for (int k = 0; k < 20 && loop.step(); ++k) {
      }
    } catch (const std::runtime_error& e) {
      // An accepted document may still not simulate (a diverging plant): a clear error, which
      // a session turns into a fault (LabSession::advance).
      maglev_fuzz::check_message(e.what(), 1000);
    }
    if (ex.duration_s / ex.sample_time_s <= 20000) {   // the prediction's cost grows with the samples
      try {
        const auto views = maglev::config::design_views(ex, nlohmann::json::object());
        check(nlohmann::json::accept(maglev::config::safe_dump(views)), "the design views are not JSON");
      } catch (const maglev::config::ConfigError& e) {
        maglev_fuzz::check_message(e.what());
      }
    }
  } catch (const maglev::config::ConfigError& e) {
    maglev_fuzz::check_message(e.what());
    const auto j = e.to_json();
    check(j["issues"].size() <= 51, "more than 51 issues");
    maglev_fuzz::check_message(maglev::config::safe_dump(j), 60000);
  }
  return 0;
}
