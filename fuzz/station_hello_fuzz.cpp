// libFuzzer target: the first message a rig station sends (parse_station_hello, station_link.h),
// from a machine the server knows only by its token.
//
// Properties: refused only with std::invalid_argument (a short, valid UTF-8 message); an accepted
// hello has a bounded software text and at most 64 rigs, and reads back the same through
// station_hello_text.
// Planted bug: a refusal that names a rig field of a hello holding "planted-bug".
#include "fuzz_common.h"

#include "maglev/server/station_link.h"

#include <cstddef>
#include <cstdint>
#include <stdexcept>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const auto h = maglev::server::parse_station_hello(text);
    maglev_fuzz::check(!h.software.empty() && h.software.size() <= 40, "an accepted hello without a bounded software");
    maglev_fuzz::check(h.rigs.is_array() && h.rigs.size() <= 64, "an accepted hello with too many rigs");
    const auto again = maglev::server::parse_station_hello(maglev::server::station_hello_text(h));
    maglev_fuzz::check(again.protocol == h.protocol && again.software == h.software && again.rigs == h.rigs,
                       "a hello that does not read back the same");
  } catch (const std::invalid_argument& e) {
    maglev_fuzz::check_message(e.what(), 400);
    if (maglev_fuzz::planted() && maglev_fuzz::holds_text(e.what(), "rigs[") && maglev_fuzz::holds_text(text, "planted-bug"))
      maglev_fuzz::planted_bug();
  }
  return 0;
}
