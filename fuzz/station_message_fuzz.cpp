// libFuzzer target: what a rig station sends after its hello (parse_station_message,
// station_link.h): its rigs' state and everything about its runs, from a machine the server
// knows only by its token.
//
// Properties: refused only with std::invalid_argument (a short, valid UTF-8 message); an
// accepted message is bounded: a chunk's data is exactly count x columns float64 values within
// kMaxChunkSamples and kMaxChunkColumns, an end's outcome is one of three, its metrics are
// numbers or null; a rigs message holds at most 64 rigs; ids and sequence numbers are positive.
// Planted bug: a refusal that names the outcome of a message holding "planted-bug".
#include "fuzz_common.h"

#include "maglev/server/station_link.h"

#include <cstddef>
#include <cstdint>
#include <stdexcept>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using maglev::server::StationMessage;
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    const StationMessage m = maglev::server::parse_station_message(text);
    switch (m.type) {
      case StationMessage::Type::rigs:
        maglev_fuzz::check(m.rigs.is_array() && m.rigs.size() <= 64, "a rigs message with too many rigs");
        break;
      case StationMessage::Type::chunk:
        maglev_fuzz::check(m.count >= 1 && m.count <= maglev::server::kMaxChunkSamples && m.columns >= 1 &&
                               m.columns <= maglev::server::kMaxChunkColumns,
                           "a chunk out of its bounds");
        maglev_fuzz::check(m.data.size() == static_cast<std::size_t>(m.count * m.columns * 8), "a chunk whose data is not count x columns values");
        break;
      case StationMessage::Type::ended:
        maglev_fuzz::check(m.outcome == "completed" || m.outcome == "stopped" || m.outcome == "fault", "an end with another outcome");
        maglev_fuzz::check(m.metrics.is_null() || m.metrics.is_object(), "an end whose metrics are not an object");
        break;
      default:
        break;
    }
    if (m.type != StationMessage::Type::rigs) maglev_fuzz::check(m.seq > 0 && m.run > 0, "a run message without its seq or run");
  } catch (const std::invalid_argument& e) {
    maglev_fuzz::check_message(e.what(), 400);
    if (maglev_fuzz::planted() && maglev_fuzz::holds_text(e.what(), "outcome") && maglev_fuzz::holds_text(text, "planted-bug"))
      maglev_fuzz::planted_bug();
  }
  return 0;
}
