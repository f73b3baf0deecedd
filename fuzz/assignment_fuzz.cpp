// libFuzzer target: the assignment spec an instructor posts (grading::parse_assignment), and the
// student's view of it.
//
// Properties: refused only with JsonTextError or GradingError (short, valid messages, bounded
// issues); an accepted spec has max_points >= 0 and its parse is repeatable. Planted bug: a
// refusal that names the value "planted-bug".
#include "fuzz_common.h"

#include "maglev/grading/assignment.h"

#include <cstddef>
#include <cstdint>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  nlohmann::json spec;
  try {
    spec = maglev::config::parse_json_text(std::string_view(reinterpret_cast<const char*>(data), size));
  } catch (const maglev::config::JsonTextError& e) {
    maglev_fuzz::check_message(e.what(), 400);
    return 0;
  }
  try {
    const auto a = maglev::grading::parse_assignment(spec);
    maglev_fuzz::check(a.max_points() >= 0.0, "negative max_points");
    const auto b = maglev::grading::parse_assignment(spec);
    maglev_fuzz::check(a.max_points() == b.max_points(), "a spec parsed twice differs");
  } catch (const maglev::grading::GradingError& e) {
    if (maglev_fuzz::planted() && maglev_fuzz::refused_planted_value(e.issues())) maglev_fuzz::planted_bug();
    maglev_fuzz::check_message(e.what());
    maglev_fuzz::check(e.to_json()["issues"].size() <= 51, "more than 51 issues");
  }
  return 0;
}
