#include "maglev/server/frame_codec.h"

#include <array>
#include <cstring>

namespace maglev::server {
namespace {

template <class T>
void put(std::string& out, std::size_t at, T v) {
  std::memcpy(out.data() + at, &v, sizeof v);
}

template <class T>
T get(std::string_view in, std::size_t at) {
  T v;
  std::memcpy(&v, in.data() + at, sizeof v);
  return v;
}

}  // namespace

std::string encode_frame(const control::Trace& trace, long first, long end) {
  const std::size_t cols = trace.columns();
  const std::size_t rows = end > first ? static_cast<std::size_t>(end - first) : 0;
  std::string frame(kFrameHeaderBytes + rows * cols * 8, '\0');
  put<std::uint32_t>(frame, 0, kFrameMagic);
  put<std::uint32_t>(frame, 4, static_cast<std::uint32_t>(cols));
  put<std::uint64_t>(frame, 8, static_cast<std::uint64_t>(first));
  put<std::uint32_t>(frame, 16, static_cast<std::uint32_t>(rows));
  char* out = frame.data() + kFrameHeaderBytes;
  // Row-major out of the column store: the column pointers once per frame, not per value.
  std::array<const double*, 64> col{};
  std::vector<const double*> many;
  const double** cp = col.data();
  if (cols > col.size()) {
    many.resize(cols);
    cp = many.data();
  }
  for (std::size_t c = 0; c < cols; ++c) cp[c] = trace.column(c).data();
  for (std::size_t r = static_cast<std::size_t>(first); r < static_cast<std::size_t>(first) + rows; ++r)
    for (std::size_t c = 0; c < cols; ++c) {
      std::memcpy(out, cp[c] + r, 8);
      out += 8;
    }
  return frame;
}

void set_frames_dropped(std::string& frame, std::uint32_t dropped) {
  if (frame.size() >= kFrameHeaderBytes) put<std::uint32_t>(frame, kFrameDroppedOffset, dropped);
}

std::optional<DecodedFrame> decode_frame(std::string_view frame) {
  if (frame.size() < kFrameHeaderBytes || get<std::uint32_t>(frame, 0) != kFrameMagic) return std::nullopt;
  DecodedFrame d;
  d.columns = get<std::uint32_t>(frame, 4);
  d.first_sample = get<std::uint64_t>(frame, 8);
  d.rows = get<std::uint32_t>(frame, 16);
  d.frames_dropped = get<std::uint32_t>(frame, kFrameDroppedOffset);
  const std::uint64_t values = std::uint64_t{d.rows} * d.columns;
  if (frame.size() - kFrameHeaderBytes != values * 8) return std::nullopt;
  d.values.resize(static_cast<std::size_t>(values));
  if (values > 0) std::memcpy(d.values.data(), frame.data() + kFrameHeaderBytes, static_cast<std::size_t>(values) * 8);
  return d;
}

}  // namespace maglev::server
