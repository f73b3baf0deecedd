// The binary sample frame of a session's stream, "MLF1" (docs/streaming.md, "Messages from
// the server", item 2), little-endian:
//   offset 0  u32 magic 0x31464C4D ("MLF1")
//          4  u32 columns C
//          8  u64 first sample index
//         16  u32 rows N
//         20  u32 frames dropped so far for this viewer (each viewer patches its own count)
//         24  N·C float64, row-major
// The one encoder is here; the one decoder of the page is web/src/stream/frames.ts.
#pragma once

#include "maglev/control/trace.h"

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace maglev::server {

inline constexpr std::uint32_t kFrameMagic = 0x31464C4Du;
inline constexpr std::size_t kFrameHeaderBytes = 24;
inline constexpr std::size_t kFrameDroppedOffset = 20;

// The frame of the trace's rows [first, end), with 0 frames dropped.
std::string encode_frame(const control::Trace& trace, long first, long end);

// Writes a viewer's count of dropped frames into an encoded frame.
void set_frames_dropped(std::string& frame, std::uint32_t dropped);

struct DecodedFrame {
  std::uint32_t columns = 0;
  std::uint64_t first_sample = 0;
  std::uint32_t rows = 0;
  std::uint32_t frames_dropped = 0;
  std::vector<double> values;   // rows · columns, row-major
};

// A frame read back (tests, tools); nullopt for a wrong magic or a length that does not match.
std::optional<DecodedFrame> decode_frame(std::string_view frame);

}  // namespace maglev::server
