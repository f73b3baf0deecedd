// The rig wire codec (hardware/protocol/rig_protocol.c): layouts byte by byte, CRC, COBS,
// every rejection path with its counter, resynchronization, and the worked example of
// docs/rig-protocol.md (read from the document itself, so the two cannot drift apart).
#include "test_paths.h"
#include "rig_protocol.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <utility>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace {

using Bytes = std::vector<uint8_t>;

Bytes encode(const rig_message& m) {
  Bytes out(RIG_MAX_FRAME + 8);
  size_t n = rig_encode(&m, out.data(), out.size());
  out.resize(n);
  return out;
}

// Reference COBS, written independently of the codec's.
Bytes cobs_encode_ref(const Bytes& in) {
  Bytes out;
  out.push_back(0);
  size_t code_at = 0;
  uint8_t code = 1;
  for (uint8_t b : in) {
    if (b == 0) {
      out[code_at] = code;
      code_at = out.size();
      out.push_back(0);
      code = 1;
    } else {
      out.push_back(b);
      ++code;
    }
  }
  out[code_at] = code;
  out.push_back(0);
  return out;
}

Bytes cobs_decode_ref(const Bytes& frame) {  // frame includes the trailing 0x00
  Bytes out;
  size_t i = 0;
  size_t end = frame.size() - 1;
  while (i < end) {
    uint8_t code = frame[i++];
    for (uint8_t k = 1; k < code; ++k) out.push_back(frame[i++]);
    if (i < end) out.push_back(0);
  }
  return out;
}

// A payload with a correct CRC: version, type, body.
Bytes payload_with_crc(uint8_t version, uint8_t type, const Bytes& body) {
  Bytes p;
  p.reserve(body.size() + 4);
  p.push_back(version);
  p.push_back(type);
  for (uint8_t b : body) p.push_back(b);
  uint16_t crc = rig_crc16(p.data(), p.size());
  p.push_back(static_cast<uint8_t>(crc & 0xFF));
  p.push_back(static_cast<uint8_t>(crc >> 8));
  return p;
}

// push_back in a loop: GCC 12 at -O3 reports false array-bounds errors for vector::insert here
void append(Bytes& to, Bytes::const_iterator first, Bytes::const_iterator last) {
  for (; first != last; ++first) to.push_back(*first);
}
void append(Bytes& to, const Bytes& from) { append(to, from.begin(), from.end()); }

uint32_t bits(float f) {
  uint32_t b;
  std::memcpy(&b, &f, sizeof b);
  return b;
}

float from_bits(uint32_t b) {
  float f;
  std::memcpy(&f, &b, sizeof f);
  return f;
}

struct Fed {
  std::vector<rig_message> messages;
  int dropped = 0;
};

Fed feed(rig_decoder& d, const Bytes& bytes) {
  Fed r;
  for (uint8_t b : bytes) {
    rig_message m;
    std::memset(&m, 0xA5, sizeof m);  // not zero: the decoder itself must terminate the strings
    rig_decode_result res = rig_decoder_feed(&d, b, &m);
    if (res == RIG_DECODE_MESSAGE) r.messages.push_back(m);
    if (res == RIG_DECODE_DROPPED) ++r.dropped;
  }
  return r;
}

// Field-by-field equality, floats by bit pattern (NaN == NaN with the same payload).
void expect_same(const rig_message& a, const rig_message& b) {
  ASSERT_EQ(a.type, b.type);
  switch (a.type) {
    case RIG_MSG_HELLO:
      EXPECT_STREQ(a.u.hello.rig_id, b.u.hello.rig_id);
      EXPECT_STREQ(a.u.hello.preset, b.u.hello.preset);
      EXPECT_EQ(a.u.hello.fw_major, b.u.hello.fw_major);
      EXPECT_EQ(a.u.hello.fw_minor, b.u.hello.fw_minor);
      EXPECT_EQ(a.u.hello.fw_patch, b.u.hello.fw_patch);
      EXPECT_EQ(a.u.hello.sample_period_us, b.u.hello.sample_period_us);
      EXPECT_EQ(bits(a.u.hello.command_min), bits(b.u.hello.command_min));
      EXPECT_EQ(bits(a.u.hello.command_max), bits(b.u.hello.command_max));
      EXPECT_EQ(bits(a.u.hello.command_rate_max), bits(b.u.hello.command_rate_max));
      EXPECT_EQ(a.u.hello.watchdog_ms, b.u.hello.watchdog_ms);
      EXPECT_EQ(bits(a.u.hello.cal_gain), bits(b.u.hello.cal_gain));
      EXPECT_EQ(bits(a.u.hello.cal_offset), bits(b.u.hello.cal_offset));
      break;
    case RIG_MSG_SAMPLE:
      EXPECT_EQ(a.u.sample.seq, b.u.sample.seq);
      EXPECT_EQ(a.u.sample.rig_time_us, b.u.sample.rig_time_us);
      EXPECT_EQ(a.u.sample.raw_gap, b.u.sample.raw_gap);
      EXPECT_EQ(a.u.sample.raw_current, b.u.sample.raw_current);
      EXPECT_EQ(bits(a.u.sample.gap_m), bits(b.u.sample.gap_m));
      EXPECT_EQ(bits(a.u.sample.current_a), bits(b.u.sample.current_a));
      EXPECT_EQ(a.u.sample.flags, b.u.sample.flags);
      break;
    case RIG_MSG_COMMAND:
      EXPECT_EQ(a.u.command.seq, b.u.command.seq);
      EXPECT_EQ(bits(a.u.command.value), bits(b.u.command.value));
      break;
    case RIG_MSG_HEARTBEAT: EXPECT_EQ(a.u.heartbeat.seq, b.u.heartbeat.seq); break;
    case RIG_MSG_FAULT:
      EXPECT_EQ(a.u.fault.code, b.u.fault.code);
      EXPECT_STREQ(a.u.fault.detail, b.u.fault.detail);
      break;
    case RIG_MSG_SAFE: EXPECT_EQ(a.u.safe.reason, b.u.safe.reason); break;
    case RIG_MSG_START:
      EXPECT_EQ(a.u.start.sample_period_us, b.u.start.sample_period_us);
      EXPECT_EQ(a.u.start.watchdog_ms, b.u.start.watchdog_ms);
      break;
    case RIG_MSG_HELLO_REQUEST: break;
    default: FAIL() << "unexpected type " << int{a.type};
  }
}

rig_message zeroed(uint8_t type) {
  rig_message m;
  std::memset(&m, 0, sizeof m);
  m.type = type;
  return m;
}

void set_str(char* dst, size_t cap, const std::string& s) {
  std::memset(dst, 0, cap);
  std::memcpy(dst, s.data(), s.size());
}

// One message of each type with extreme values.
std::vector<rig_message> extreme_messages() {
  std::vector<rig_message> v;
  rig_message h = zeroed(RIG_MSG_HELLO);
  set_str(h.u.hello.rig_id, sizeof h.u.hello.rig_id, "ABCDEFGHIJKLMNOP");  // 16: no room for a NUL
  set_str(h.u.hello.preset, sizeof h.u.hello.preset, "cauca-lowcost-xy");
  h.u.hello.fw_major = 255;
  h.u.hello.fw_minor = 0;
  h.u.hello.fw_patch = 128;
  h.u.hello.sample_period_us = 0xFFFFFFFFu;
  h.u.hello.command_min = -std::numeric_limits<float>::max();
  h.u.hello.command_max = std::numeric_limits<float>::infinity();
  h.u.hello.command_rate_max = std::numeric_limits<float>::quiet_NaN();
  h.u.hello.watchdog_ms = 0xFFFF;
  h.u.hello.cal_gain = std::numeric_limits<float>::denorm_min();
  h.u.hello.cal_offset = -0.0f;
  v.push_back(h);

  rig_message s = zeroed(RIG_MSG_SAMPLE);
  s.u.sample.seq = 0xFFFFFFFFu;
  s.u.sample.rig_time_us = 0x80000001u;
  s.u.sample.raw_gap = 0xFFFF;
  s.u.sample.raw_current = 0xFFFF;
  s.u.sample.gap_m = std::numeric_limits<float>::min();
  s.u.sample.current_a = std::numeric_limits<float>::quiet_NaN();
  s.u.sample.flags = 0xFF;
  v.push_back(s);

  rig_message c = zeroed(RIG_MSG_COMMAND);
  c.u.command.seq = 0xFFFFFFFFu;
  c.u.command.value = -std::numeric_limits<float>::infinity();
  v.push_back(c);

  rig_message hb = zeroed(RIG_MSG_HEARTBEAT);
  hb.u.heartbeat.seq = 0xFFFFFFFFu;
  v.push_back(hb);

  rig_message f = zeroed(RIG_MSG_FAULT);
  f.u.fault.code = 0xFF;
  set_str(f.u.fault.detail, sizeof f.u.fault.detail, "0123456789abcdefghijklmnopqrstuv");  // 32
  v.push_back(f);

  rig_message sf = zeroed(RIG_MSG_SAFE);
  sf.u.safe.reason = 0xFF;
  v.push_back(sf);

  v.push_back(zeroed(RIG_MSG_HELLO_REQUEST));

  rig_message st = zeroed(RIG_MSG_START);
  st.u.start.sample_period_us = 0xFFFFFFFFu;
  st.u.start.watchdog_ms = 0xFFFF;
  v.push_back(st);
  return v;
}

const uint8_t kAllTypes[] = {RIG_MSG_HELLO,     RIG_MSG_SAMPLE, RIG_MSG_COMMAND,       RIG_MSG_HEARTBEAT,
                             RIG_MSG_FAULT,     RIG_MSG_SAFE,   RIG_MSG_HELLO_REQUEST, RIG_MSG_START};
// The body lengths of docs/rig-protocol.md, in the order of kAllTypes.
const size_t kBodyLen[] = {61, 21, 8, 4, 33, 1, 0, 6};

}  // namespace

TEST(RigCrc, KnownAnswer) {
  const char* text = "123456789";
  EXPECT_EQ(rig_crc16(reinterpret_cast<const uint8_t*>(text), 9), 0x29B1);
  EXPECT_EQ(rig_crc16(nullptr, 0), 0xFFFF);  // the init value, no final xor
  const uint8_t a[] = {'A'};
  EXPECT_EQ(rig_crc16(a, 1), 0xB915);
}

TEST(RigCodec, RoundTripEveryTypeWithExtremeValues) {
  for (const rig_message& m : extreme_messages()) {
    SCOPED_TRACE(rig_msg_name(m.type));
    Bytes frame = encode(m);
    ASSERT_FALSE(frame.empty());
    rig_decoder d;
    rig_decoder_init(&d);
    Fed r = feed(d, frame);
    ASSERT_EQ(r.messages.size(), 1u);
    EXPECT_EQ(r.dropped, 0);
    expect_same(m, r.messages[0]);
    EXPECT_EQ(d.stats.frames_ok, 1u);
    EXPECT_EQ(d.stats.bytes_discarded, 0u);
  }
}

TEST(RigCodec, RoundTripAllZeroMessages) {
  for (uint8_t type : kAllTypes) {
    SCOPED_TRACE(rig_msg_name(type));
    rig_message m = zeroed(type);
    rig_decoder d;
    rig_decoder_init(&d);
    Fed r = feed(d, encode(m));
    ASSERT_EQ(r.messages.size(), 1u);
    expect_same(m, r.messages[0]);
  }
}

TEST(RigCodec, NanCurrentKeepsItsBits) {
  rig_message m = zeroed(RIG_MSG_SAMPLE);
  m.u.sample.current_a = from_bits(0x7FC00123u);  // a quiet NaN with a payload
  m.u.sample.gap_m = from_bits(0xFFC00000u);      // the negative default NaN
  rig_decoder d;
  rig_decoder_init(&d);
  Fed r = feed(d, encode(m));
  ASSERT_EQ(r.messages.size(), 1u);
  EXPECT_TRUE(std::isnan(r.messages[0].u.sample.current_a));
  EXPECT_EQ(bits(r.messages[0].u.sample.current_a), 0x7FC00123u);
  EXPECT_EQ(bits(r.messages[0].u.sample.gap_m), 0xFFC00000u);
}

TEST(RigCodec, BodyLengthsAndFrameHasOnlyTheFinalZero) {
  for (size_t t = 0; t < sizeof kAllTypes; ++t) {
    SCOPED_TRACE(rig_msg_name(kAllTypes[t]));
    Bytes frame = encode(zeroed(kAllTypes[t]));
    ASSERT_GE(frame.size(), 2u);
    // payload = 2 + body + 2; COBS adds one byte (no block reaches 254); plus the delimiter
    EXPECT_EQ(frame.size(), 2 + kBodyLen[t] + 2 + 1 + 1);
    EXPECT_LE(frame.size(), RIG_MAX_FRAME);
    EXPECT_EQ(frame.back(), 0);
    for (size_t i = 0; i + 1 < frame.size(); ++i) EXPECT_NE(frame[i], 0) << "at " << i;
    Bytes payload = cobs_decode_ref(frame);
    ASSERT_EQ(payload.size(), 2 + kBodyLen[t] + 2);
    EXPECT_EQ(payload[0], RIG_PROTOCOL_VERSION);
    EXPECT_EQ(payload[1], kAllTypes[t]);
  }
}

// The byte offsets of docs/rig-protocol.md, checked on the decoded payload.
TEST(RigLayout, Hello) {
  rig_message m = zeroed(RIG_MSG_HELLO);
  set_str(m.u.hello.rig_id, sizeof m.u.hello.rig_id, "rig-1");
  set_str(m.u.hello.preset, sizeof m.u.hello.preset, "cauca-lowcost");
  m.u.hello.fw_major = 1;
  m.u.hello.fw_minor = 2;
  m.u.hello.fw_patch = 3;
  m.u.hello.sample_period_us = 0x11223344u;
  m.u.hello.command_min = 0.0f;
  m.u.hello.command_max = 1.0f;
  m.u.hello.command_rate_max = 2.0f;
  m.u.hello.watchdog_ms = 0xA1B2;
  m.u.hello.cal_gain = -1.0f;
  m.u.hello.cal_offset = 0.5f;
  Bytes p = cobs_decode_ref(encode(m));
  ASSERT_EQ(p.size(), 65u);
  const uint8_t* b = p.data() + 2;
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(b), 16), std::string("rig-1\0\0\0\0\0\0\0\0\0\0\0", 16));
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(b + 16), 16), std::string("cauca-lowcost\0\0\0", 16));
  EXPECT_EQ(b[32], 1);
  EXPECT_EQ(b[33], 2);
  EXPECT_EQ(b[34], 3);
  EXPECT_EQ(Bytes(b + 35, b + 39), (Bytes{0x44, 0x33, 0x22, 0x11}));
  EXPECT_EQ(Bytes(b + 39, b + 43), (Bytes{0x00, 0x00, 0x00, 0x00}));
  EXPECT_EQ(Bytes(b + 43, b + 47), (Bytes{0x00, 0x00, 0x80, 0x3F}));
  EXPECT_EQ(Bytes(b + 47, b + 51), (Bytes{0x00, 0x00, 0x00, 0x40}));
  EXPECT_EQ(Bytes(b + 51, b + 53), (Bytes{0xB2, 0xA1}));
  EXPECT_EQ(Bytes(b + 53, b + 57), (Bytes{0x00, 0x00, 0x80, 0xBF}));
  EXPECT_EQ(Bytes(b + 57, b + 61), (Bytes{0x00, 0x00, 0x00, 0x3F}));
  uint16_t crc = rig_crc16(p.data(), 63);
  EXPECT_EQ(p[63], crc & 0xFF);
  EXPECT_EQ(p[64], crc >> 8);
}

TEST(RigLayout, SampleCommandHeartbeatFaultSafeStart) {
  rig_message s = zeroed(RIG_MSG_SAMPLE);
  s.u.sample.seq = 0x01020304u;
  s.u.sample.rig_time_us = 0x05060708u;
  s.u.sample.raw_gap = 0x090A;
  s.u.sample.raw_current = 0x0B0C;
  s.u.sample.gap_m = 1.0f;
  s.u.sample.current_a = -2.0f;
  s.u.sample.flags = RIG_SAMPLE_OUTPUT_ZERO | RIG_SAMPLE_COMMAND_CLAMPED;
  EXPECT_EQ(cobs_decode_ref(encode(s)),
            payload_with_crc(1, RIG_MSG_SAMPLE, {0x04, 0x03, 0x02, 0x01, 0x08, 0x07, 0x06, 0x05, 0x0A, 0x09, 0x0C,
                                                 0x0B, 0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0xC0, 0x03}));
  rig_message c = zeroed(RIG_MSG_COMMAND);
  c.u.command.seq = 0xDEADBEEFu;
  c.u.command.value = 0.25f;
  EXPECT_EQ(cobs_decode_ref(encode(c)),
            payload_with_crc(1, RIG_MSG_COMMAND, {0xEF, 0xBE, 0xAD, 0xDE, 0x00, 0x00, 0x80, 0x3E}));
  rig_message hb = zeroed(RIG_MSG_HEARTBEAT);
  hb.u.heartbeat.seq = 7;
  EXPECT_EQ(cobs_decode_ref(encode(hb)), payload_with_crc(1, RIG_MSG_HEARTBEAT, {0x07, 0x00, 0x00, 0x00}));
  rig_message f = zeroed(RIG_MSG_FAULT);
  f.u.fault.code = RIG_FAULT_WATCHDOG;
  set_str(f.u.fault.detail, sizeof f.u.fault.detail, "wd");
  Bytes fb(33, 0);
  fb[0] = 1;
  fb[1] = 'w';
  fb[2] = 'd';
  EXPECT_EQ(cobs_decode_ref(encode(f)), payload_with_crc(1, RIG_MSG_FAULT, fb));
  rig_message sf = zeroed(RIG_MSG_SAFE);
  sf.u.safe.reason = RIG_FAULT_SAFE_REQUESTED;
  EXPECT_EQ(cobs_decode_ref(encode(sf)), payload_with_crc(1, RIG_MSG_SAFE, {0x04}));
  EXPECT_EQ(cobs_decode_ref(encode(zeroed(RIG_MSG_HELLO_REQUEST))), payload_with_crc(1, RIG_MSG_HELLO_REQUEST, {}));
  EXPECT_EQ(encode(zeroed(RIG_MSG_HELLO_REQUEST)), (Bytes{0x05, 0x01, 0x07, 0xD9, 0x5E, 0x00}));  // as in the doc
  rig_message st = zeroed(RIG_MSG_START);
  st.u.start.sample_period_us = 1000;
  st.u.start.watchdog_ms = 50;
  EXPECT_EQ(cobs_decode_ref(encode(st)), payload_with_crc(1, RIG_MSG_START, {0xE8, 0x03, 0x00, 0x00, 0x32, 0x00}));
}

TEST(RigCodec, StringsAreNulPaddedAndBounded) {
  rig_message m = zeroed(RIG_MSG_HELLO);
  std::memset(m.u.hello.rig_id, 'X', sizeof m.u.hello.rig_id);  // 17 bytes, no terminator at all
  set_str(m.u.hello.preset, sizeof m.u.hello.preset, "");
  rig_decoder d;
  rig_decoder_init(&d);
  Fed r = feed(d, encode(m));
  ASSERT_EQ(r.messages.size(), 1u);
  EXPECT_EQ(std::string(r.messages[0].u.hello.rig_id), std::string(16, 'X'));  // cut at 16, terminated
  EXPECT_EQ(r.messages[0].u.hello.rig_id[16], '\0');
  EXPECT_STREQ(r.messages[0].u.hello.preset, "");
}

TEST(RigCodec, EncodeRefusesUnknownTypeAndSmallBuffer) {
  uint8_t out[RIG_MAX_FRAME];
  rig_message m = zeroed(0x09);
  EXPECT_EQ(rig_encode(&m, out, sizeof out), 0u);
  m.type = 0;
  EXPECT_EQ(rig_encode(&m, out, sizeof out), 0u);
  for (const rig_message& x : extreme_messages()) {
    size_t n = rig_encode(&x, out, sizeof out);
    ASSERT_GT(n, 0u);
    uint8_t small[RIG_MAX_FRAME];
    for (size_t cap = 0; cap < n; ++cap) EXPECT_EQ(rig_encode(&x, small, cap), 0u) << "cap " << cap;
    EXPECT_EQ(rig_encode(&x, small, n), n);
    EXPECT_EQ(std::memcmp(small, out, n), 0);
  }
}

// A zero byte at every position of the body and of the CRC is escaped by COBS and comes back.
TEST(RigCobs, ZeroAtEveryPosition) {
  // SAMPLE body: 21 bytes. Positions 0..20 are body bytes; the CRC's two bytes get a zero by
  // searching the rig_time_us field for a value that makes the CRC's low or high byte zero.
  for (size_t pos = 0; pos < 21 + 2; ++pos) {
    SCOPED_TRACE(pos);
    Bytes body(21, 0x5A);
    Bytes payload;
    if (pos < 21) {
      body[pos] = 0;
      payload = payload_with_crc(1, RIG_MSG_SAMPLE, body);
    } else {
      for (uint32_t k = 1;; ++k) {
        body[4] = static_cast<uint8_t>(k);
        body[5] = static_cast<uint8_t>(k >> 8);
        payload = payload_with_crc(1, RIG_MSG_SAMPLE, body);
        if (payload[2 + pos] == 0 && payload[2 + (pos == 21 ? 22 : 21)] != 0) break;
        ASSERT_LT(k, 70000u);
      }
    }
    Bytes frame = cobs_encode_ref(payload);
    rig_decoder d;
    rig_decoder_init(&d);
    Fed r = feed(d, frame);
    ASSERT_EQ(r.messages.size(), 1u);
    // and the codec's own encoder produces exactly the reference frame
    EXPECT_EQ(encode(r.messages[0]), frame);
  }
  // runs of zeros, the whole body zero, zeros at both ends
  for (Bytes body : {Bytes(21, 0), Bytes{0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0}}) {
    Bytes frame = cobs_encode_ref(payload_with_crc(1, RIG_MSG_SAMPLE, body));
    rig_decoder d;
    rig_decoder_init(&d);
    Fed r = feed(d, frame);
    ASSERT_EQ(r.messages.size(), 1u);
    EXPECT_EQ(encode(r.messages[0]), frame);
  }
}

TEST(RigDecoder, EmptyFramesAreIgnoredSilently) {
  rig_decoder d;
  rig_decoder_init(&d);
  Fed r = feed(d, Bytes{0, 0, 0, 0});
  EXPECT_TRUE(r.messages.empty());
  EXPECT_EQ(r.dropped, 0);
  EXPECT_EQ(d.stats.frames_ok + d.stats.crc_errors + d.stats.framing_errors + d.stats.version_errors +
                d.stats.unknown_types + d.stats.bytes_discarded,
            0u);
  // and a frame right after them still decodes
  rig_message m = zeroed(RIG_MSG_HEARTBEAT);
  m.u.heartbeat.seq = 42;
  r = feed(d, encode(m));
  ASSERT_EQ(r.messages.size(), 1u);
  EXPECT_EQ(r.messages[0].u.heartbeat.seq, 42u);
}

TEST(RigDecoder, CorruptedByteIsACrcError) {
  rig_message m = zeroed(RIG_MSG_COMMAND);
  m.u.command.seq = 1;
  m.u.command.value = 0.5f;
  Bytes payload = cobs_decode_ref(encode(m));
  rig_decoder d;
  rig_decoder_init(&d);
  uint32_t expected_discarded = 0;
  // every single-bit error of the payload (CRC-16 detects them all)
  for (size_t i = 0; i < payload.size(); ++i) {
    for (int bit = 0; bit < 8; ++bit) {
      Bytes bad = payload;
      bad[i] = static_cast<uint8_t>(bad[i] ^ (1u << bit));
      Bytes frame = cobs_encode_ref(bad);
      expected_discarded += static_cast<uint32_t>(frame.size());
      Fed r = feed(d, frame);
      EXPECT_TRUE(r.messages.empty()) << i << ":" << bit;
      EXPECT_EQ(r.dropped, 1);
    }
  }
  EXPECT_EQ(d.stats.crc_errors, 8u * payload.size());
  EXPECT_EQ(d.stats.framing_errors, 0u);
  EXPECT_EQ(d.stats.version_errors, 0u);
  EXPECT_EQ(d.stats.unknown_types, 0u);
  EXPECT_EQ(d.stats.frames_ok, 0u);
  EXPECT_EQ(d.stats.bytes_discarded, expected_discarded);
}

TEST(RigDecoder, CorruptedByteOnTheWire) {
  // the worked example with its 0x3F (the float's top byte) changed to 0x3E
  Bytes frame{0x04, 0x01, 0x03, 0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x04, 0x3E, 0x57, 0x23, 0x00};
  rig_decoder d;
  rig_decoder_init(&d);
  rig_message out = zeroed(RIG_MSG_SAFE);
  out.u.safe.reason = 77;
  rig_decode_result last = RIG_DECODE_MORE;
  for (uint8_t b : frame) last = rig_decoder_feed(&d, b, &out);
  EXPECT_EQ(last, RIG_DECODE_DROPPED);
  EXPECT_EQ(d.stats.crc_errors, 1u);
  EXPECT_EQ(d.stats.bytes_discarded, 14u);
  EXPECT_EQ(out.type, RIG_MSG_SAFE);  // *out is left alone on a dropped frame
  EXPECT_EQ(out.u.safe.reason, 77);
}

TEST(RigDecoder, TruncatedFrames) {
  rig_message m = zeroed(RIG_MSG_COMMAND);
  m.u.command.seq = 1;
  m.u.command.value = 0.5f;
  Bytes frame = encode(m);  // 04 01 03 01 01 01 01 01 01 04 3F 57 23 00
  ASSERT_EQ(frame.size(), 14u);
  rig_decoder d;
  rig_decoder_init(&d);
  uint32_t discarded = 0;
  for (size_t keep = 1; keep + 1 < frame.size(); ++keep) {
    Bytes cut(frame.begin(), frame.begin() + static_cast<long>(keep));
    cut.push_back(0);
    discarded += static_cast<uint32_t>(cut.size());
    Fed r = feed(d, cut);
    EXPECT_TRUE(r.messages.empty()) << keep;
    EXPECT_EQ(r.dropped, 1) << keep;
  }
  EXPECT_EQ(d.stats.frames_ok, 0u);
  EXPECT_EQ(d.stats.crc_errors + d.stats.framing_errors + d.stats.version_errors + d.stats.unknown_types, 12u);
  EXPECT_EQ(d.stats.bytes_discarded, discarded);
  // "04 01 03 01 | 00" decodes to 3 bytes: too short for version+type+CRC
  rig_decoder_init(&d);
  feed(d, Bytes{0x04, 0x01, 0x03, 0x01, 0x00});
  EXPECT_EQ(d.stats.framing_errors, 1u);
  // the last block cut short: its code promises more bytes than there are
  rig_decoder_init(&d);
  feed(d, Bytes{0x04, 0x01, 0x03, 0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x04, 0x3F, 0x57, 0x00});
  EXPECT_EQ(d.stats.framing_errors, 1u);
  EXPECT_EQ(d.stats.bytes_discarded, 13u);
  // cut at a block boundary: valid COBS, the CRC does not match
  rig_decoder_init(&d);
  feed(d, Bytes{0x04, 0x01, 0x03, 0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x00});
  EXPECT_EQ(d.stats.crc_errors, 1u);
  EXPECT_EQ(d.stats.framing_errors, 0u);
}

TEST(RigDecoder, WrongLengthForTypeIsAFramingError) {
  for (size_t t = 0; t < sizeof kAllTypes; ++t) {
    SCOPED_TRACE(rig_msg_name(kAllTypes[t]));
    rig_decoder d;
    rig_decoder_init(&d);
    uint32_t discarded = 0;
    for (size_t len : {kBodyLen[t] + 1, kBodyLen[t] + 2, kBodyLen[t] == 0 ? kBodyLen[t] + 3 : kBodyLen[t] - 1}) {
      Bytes frame = cobs_encode_ref(payload_with_crc(1, kAllTypes[t], Bytes(len, 0x31)));
      discarded += static_cast<uint32_t>(frame.size());
      Fed r = feed(d, frame);
      EXPECT_TRUE(r.messages.empty());
    }
    EXPECT_EQ(d.stats.framing_errors, 3u);
    EXPECT_EQ(d.stats.crc_errors, 0u);
    EXPECT_EQ(d.stats.bytes_discarded, discarded);
    // the right length (no padding issue with 0x31 bytes: strings of 16 and 32 '1's) decodes
    Fed ok = feed(d, cobs_encode_ref(payload_with_crc(1, kAllTypes[t], Bytes(kBodyLen[t], 0x31))));
    EXPECT_EQ(ok.messages.size(), 1u);
  }
}

TEST(RigDecoder, WrongVersionAndUnknownType) {
  rig_decoder d;
  rig_decoder_init(&d);
  for (uint8_t v : {uint8_t{0}, uint8_t{2}, uint8_t{0xFF}}) {
    Fed r = feed(d, cobs_encode_ref(payload_with_crc(v, RIG_MSG_HEARTBEAT, {1, 2, 3, 4})));
    EXPECT_EQ(r.dropped, 1);
  }
  EXPECT_EQ(d.stats.version_errors, 3u);
  for (uint8_t t : {uint8_t{0}, uint8_t{9}, uint8_t{0x80}, uint8_t{0xFF}}) {
    Fed r = feed(d, cobs_encode_ref(payload_with_crc(1, t, {1, 2, 3, 4})));
    EXPECT_EQ(r.dropped, 1);
  }
  EXPECT_EQ(d.stats.unknown_types, 4u);
  EXPECT_EQ(d.stats.version_errors, 3u);
  EXPECT_EQ(d.stats.crc_errors, 0u);
  EXPECT_EQ(d.stats.framing_errors, 0u);
  EXPECT_EQ(d.stats.frames_ok, 0u);
}

TEST(RigDecoder, StringPaddingMustBeZero) {
  Bytes body(33, 0);
  body[0] = RIG_FAULT_INTERNAL;
  body[1] = 'a';
  body[3] = 'b';  // a byte after the terminating NUL
  rig_decoder d;
  rig_decoder_init(&d);
  Fed r = feed(d, cobs_encode_ref(payload_with_crc(1, RIG_MSG_FAULT, body)));
  EXPECT_TRUE(r.messages.empty());
  EXPECT_EQ(d.stats.framing_errors, 1u);
  body[3] = 0;
  r = feed(d, cobs_encode_ref(payload_with_crc(1, RIG_MSG_FAULT, body)));
  ASSERT_EQ(r.messages.size(), 1u);
  EXPECT_STREQ(r.messages[0].u.fault.detail, "a");
}

TEST(RigDecoder, OverlongFrameIsDroppedAtItsDelimiter) {
  rig_decoder d;
  rig_decoder_init(&d);
  Bytes junk(300, 0x42);
  junk.push_back(0);
  rig_message m = zeroed(RIG_MSG_HEARTBEAT);
  m.u.heartbeat.seq = 9;
  Bytes good = encode(m);
  Bytes stream = junk;
  append(stream, good);
  Fed r = feed(d, stream);
  ASSERT_EQ(r.messages.size(), 1u);
  EXPECT_EQ(r.messages[0].u.heartbeat.seq, 9u);
  EXPECT_EQ(r.dropped, 1);
  EXPECT_EQ(d.stats.framing_errors, 1u);
  EXPECT_EQ(d.stats.bytes_discarded, 301u);
  EXPECT_EQ(d.stats.frames_ok, 1u);
  // one byte more than the buffer holds: counted as discarded as it arrives, dropped at the 0x00
  rig_decoder_init(&d);
  r = feed(d, Bytes(RIG_MAX_FRAME + 1, 0x01));
  r = feed(d, Bytes{0});
  EXPECT_EQ(r.dropped, 1);
  EXPECT_EQ(d.stats.framing_errors, 1u);
  EXPECT_EQ(d.stats.bytes_discarded, RIG_MAX_FRAME + 2);
}

TEST(RigDecoder, GarbageBetweenAndInsideFrames) {
  rig_message a = zeroed(RIG_MSG_COMMAND);
  a.u.command.seq = 10;
  a.u.command.value = 0.1f;
  rig_message b = zeroed(RIG_MSG_COMMAND);
  b.u.command.seq = 11;
  b.u.command.value = 0.2f;
  Bytes fa = encode(a), fb = encode(b);
  Bytes stream{0x11, 0x22, 0x33, 0x00};  // code 0x11 promises 16 bytes: bad COBS
  append(stream, fa);
  append(stream, Bytes{0x55, 0x00, 0x66, 0x77, 0x00});  // two more bad frames
  append(stream, fb);
  rig_decoder d;
  rig_decoder_init(&d);
  Fed r = feed(d, stream);
  ASSERT_EQ(r.messages.size(), 2u);
  EXPECT_EQ(r.messages[0].u.command.seq, 10u);
  EXPECT_EQ(r.messages[1].u.command.seq, 11u);
  EXPECT_EQ(r.dropped, 3);
  EXPECT_EQ(d.stats.frames_ok, 2u);
  EXPECT_EQ(d.stats.framing_errors, 3u);
  EXPECT_EQ(d.stats.bytes_discarded, 9u);

  // garbage without a delimiter glued to the front of a frame: that frame is lost, the next is not
  rig_decoder_init(&d);
  stream = {0xAB, 0xCD};
  append(stream, fa);
  append(stream, fb);
  r = feed(d, stream);
  ASSERT_EQ(r.messages.size(), 1u);
  EXPECT_EQ(r.messages[0].u.command.seq, 11u);
  EXPECT_EQ(d.stats.bytes_discarded, 2u + fa.size());

  // a 0x00 inside a frame splits it into two bad frames; the next frame decodes
  for (size_t at = 1; at + 1 < fa.size(); ++at) {
    SCOPED_TRACE(at);
    rig_decoder_init(&d);
    stream.assign(fa.begin(), fa.begin() + static_cast<long>(at));
    stream.push_back(0x00);
    append(stream, fa.begin() + static_cast<long>(at), fa.end());
    append(stream, fb);
    r = feed(d, stream);
    ASSERT_EQ(r.messages.size(), 1u);
    EXPECT_EQ(r.messages[0].u.command.seq, 11u);
    EXPECT_EQ(r.dropped, 2);
    EXPECT_EQ(d.stats.crc_errors + d.stats.framing_errors + d.stats.version_errors + d.stats.unknown_types, 2u);
    EXPECT_EQ(d.stats.bytes_discarded, fa.size() + 1);
  }
}

TEST(RigDecoder, DecodePayloadDirectly) {
  rig_message out;
  Bytes p = payload_with_crc(1, RIG_MSG_SAFE, {RIG_FAULT_SAFE_REQUESTED});
  ASSERT_EQ(rig_decode_payload(p.data(), p.size(), &out, nullptr), 1);
  EXPECT_EQ(out.type, RIG_MSG_SAFE);
  EXPECT_EQ(out.u.safe.reason, RIG_FAULT_SAFE_REQUESTED);
  rig_decoder_stats st;
  std::memset(&st, 0, sizeof st);
  EXPECT_EQ(rig_decode_payload(p.data(), 3, &out, &st), 0);
  EXPECT_EQ(st.framing_errors, 1u);
  p[2] ^= 0x10;
  EXPECT_EQ(rig_decode_payload(p.data(), p.size(), &out, &st), 0);
  EXPECT_EQ(st.crc_errors, 1u);
  EXPECT_EQ(rig_decode_payload(p.data(), p.size(), &out, nullptr), 0);
}

TEST(RigNames, MessagesAndFaults) {
  EXPECT_STREQ(rig_msg_name(RIG_MSG_HELLO), "HELLO");
  EXPECT_STREQ(rig_msg_name(RIG_MSG_SAMPLE), "SAMPLE");
  EXPECT_STREQ(rig_msg_name(RIG_MSG_COMMAND), "COMMAND");
  EXPECT_STREQ(rig_msg_name(RIG_MSG_HEARTBEAT), "HEARTBEAT");
  EXPECT_STREQ(rig_msg_name(RIG_MSG_FAULT), "FAULT");
  EXPECT_STREQ(rig_msg_name(RIG_MSG_SAFE), "SAFE");
  EXPECT_STREQ(rig_msg_name(RIG_MSG_HELLO_REQUEST), "HELLO_REQUEST");
  EXPECT_STREQ(rig_msg_name(RIG_MSG_START), "START");
  EXPECT_STREQ(rig_msg_name(0), "UNKNOWN");
  EXPECT_STREQ(rig_msg_name(9), "UNKNOWN");
  EXPECT_STREQ(rig_fault_name(RIG_FAULT_NONE), "NONE");
  EXPECT_STREQ(rig_fault_name(RIG_FAULT_WATCHDOG), "WATCHDOG");
  EXPECT_STREQ(rig_fault_name(RIG_FAULT_COMMAND_RANGE), "COMMAND_RANGE");
  EXPECT_STREQ(rig_fault_name(RIG_FAULT_SENSOR_RANGE), "SENSOR_RANGE");
  EXPECT_STREQ(rig_fault_name(RIG_FAULT_SAFE_REQUESTED), "SAFE_REQUESTED");
  EXPECT_STREQ(rig_fault_name(RIG_FAULT_OVERRUN), "OVERRUN");
  EXPECT_STREQ(rig_fault_name(RIG_FAULT_INTERNAL), "INTERNAL");
  EXPECT_STREQ(rig_fault_name(7), "UNKNOWN");
}

// 1000 random frames, fed byte by byte with random garbage (zeros included) between some of them
// and some frames damaged: every intact frame comes out, in order, and nothing else; the stats
// account for every byte of the stream.
TEST(RigDecoder, StreamOfMixedFramesWithGarbage) {
  std::mt19937 rng(20261215u);
  auto r32 = [&] { return static_cast<uint32_t>(rng()); };
  auto r8 = [&] { return static_cast<uint8_t>(rng() & 0xFF); };
  auto chance = [&](unsigned percent) { return rng() % 100 < percent; };
  Bytes stream;
  std::vector<rig_message> expected;
  size_t intact_bytes = 0;
  bool synced = true;  // the previous byte on the wire was a 0x00
  for (int i = 0; i < 1000; ++i) {
    rig_message m = zeroed(kAllTypes[rng() % 8]);
    switch (m.type) {
      case RIG_MSG_HELLO:
        set_str(m.u.hello.rig_id, sizeof m.u.hello.rig_id, std::string(rng() % 17, 'r'));
        set_str(m.u.hello.preset, sizeof m.u.hello.preset, "cauca-lowcost");
        m.u.hello.sample_period_us = r32();
        m.u.hello.command_max = from_bits(r32());
        m.u.hello.watchdog_ms = static_cast<uint16_t>(rng());
        m.u.hello.cal_gain = from_bits(r32());
        break;
      case RIG_MSG_SAMPLE:
        m.u.sample.seq = static_cast<uint32_t>(i);
        m.u.sample.rig_time_us = r32();
        m.u.sample.raw_gap = static_cast<uint16_t>(rng() % 1024);
        m.u.sample.raw_current = 0xFFFF;
        m.u.sample.gap_m = from_bits(r32());
        m.u.sample.current_a = std::numeric_limits<float>::quiet_NaN();
        m.u.sample.flags = r8();
        break;
      case RIG_MSG_COMMAND:
        m.u.command.seq = r32();
        m.u.command.value = from_bits(r32());
        break;
      case RIG_MSG_HEARTBEAT: m.u.heartbeat.seq = rng() % 3 == 0 ? 0u : r32(); break;
      case RIG_MSG_FAULT:
        m.u.fault.code = r8();
        set_str(m.u.fault.detail, sizeof m.u.fault.detail, std::string(rng() % 33, 'f'));
        break;
      case RIG_MSG_SAFE: m.u.safe.reason = r8(); break;
      case RIG_MSG_START:
        m.u.start.sample_period_us = r32();
        m.u.start.watchdog_ms = static_cast<uint16_t>(rng());
        break;
      default: break;
    }
    Bytes frame = encode(m);
    ASSERT_FALSE(frame.empty());
    bool damaged = chance(10);
    if (damaged) {  // one byte before the delimiter replaced by another non-zero value
      size_t at = rng() % (frame.size() - 1);
      frame[at] = static_cast<uint8_t>(frame[at] % 255 + 1);  // 1..254 -> +1, 255 -> 1
    }
    if (synced && !damaged) {
      expected.push_back(m);
      intact_bytes += frame.size();
    }
    append(stream, frame);
    synced = true;
    if (chance(30)) {  // garbage after the frame, sometimes ending in a 0x00, sometimes not
      size_t n = 1 + rng() % 40;
      for (size_t k = 0; k < n; ++k) stream.push_back(chance(12) ? 0 : r8());
      synced = stream.back() == 0;
    }
  }
  if (stream.back() != 0) stream.push_back(0);  // so that every byte belongs to a finished frame
  rig_decoder d;
  rig_decoder_init(&d);
  Fed r = feed(d, stream);
  ASSERT_GT(expected.size(), 600u);  // 658 with this seed
  ASSERT_EQ(r.messages.size(), expected.size());
  for (size_t i = 0; i < expected.size(); ++i) {
    SCOPED_TRACE(i);
    expect_same(expected[i], r.messages[i]);
  }
  EXPECT_EQ(d.stats.frames_ok, expected.size());
  // every byte is in a decoded frame, in a dropped frame, or is an empty frame's delimiter
  size_t zeros = 0, empty = 0;
  for (size_t i = 0; i < stream.size(); ++i) {
    if (stream[i] != 0) continue;
    ++zeros;
    if (i == 0 || stream[i - 1] == 0) ++empty;
  }
  EXPECT_EQ(intact_bytes + d.stats.bytes_discarded + empty, stream.size());
  uint32_t errors = d.stats.crc_errors + d.stats.framing_errors + d.stats.version_errors + d.stats.unknown_types;
  EXPECT_EQ(errors, zeros - empty - expected.size());
  EXPECT_EQ(static_cast<size_t>(r.dropped), errors);
  EXPECT_GT(d.stats.crc_errors, 0u);
  EXPECT_GT(d.stats.framing_errors, 0u);
}

// The worked example of docs/rig-protocol.md: the hex after the marker line must be what the codec
// produces for COMMAND(seq 1, value 0.5), and must decode back to it.
TEST(RigDoc, WorkedExampleMatchesTheCodec) {
  std::ifstream doc(std::string(MAGLEV_SOURCE_DIR) + "/docs/rig-protocol.md");
  ASSERT_TRUE(doc.good());
  std::string line;
  bool marker = false;
  std::string hex;
  while (std::getline(doc, line)) {
    if (line.find("<!-- worked-example-frame") != std::string::npos) {
      marker = true;
      continue;
    }
    if (marker && line.rfind("```", 0) == 0) {
      if (!hex.empty()) break;
      continue;
    }
    if (marker) hex += line + " ";
  }
  ASSERT_TRUE(marker);
  Bytes from_doc;
  std::istringstream in(hex);
  std::string tok;
  while (in >> tok) from_doc.push_back(static_cast<uint8_t>(std::stoul(tok, nullptr, 16)));
  rig_message m = zeroed(RIG_MSG_COMMAND);
  m.u.command.seq = 1;
  m.u.command.value = 0.5f;
  EXPECT_EQ(encode(m), from_doc);
  EXPECT_EQ(from_doc, (Bytes{0x04, 0x01, 0x03, 0x01, 0x01, 0x01, 0x01, 0x01, 0x01, 0x04, 0x3F, 0x57, 0x23, 0x00}));
  rig_decoder d;
  rig_decoder_init(&d);
  Fed r = feed(d, from_doc);
  ASSERT_EQ(r.messages.size(), 1u);
  expect_same(m, r.messages[0]);
}

// The fuzzer's committed seed corpus (hardware/fuzz/corpus, written by hardware/fuzz/make_corpus.c)
// must stay valid frames of this protocol version.
TEST(RigFuzzCorpus, SeedsAreValidFrames) {
  const std::string dir = std::string(MAGLEV_SOURCE_DIR) + "/hardware/fuzz/corpus/";
  auto read = [&](const std::string& name) {
    std::ifstream in(dir + name, std::ios::binary);
    EXPECT_TRUE(in.good()) << name;
    return Bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  };
  const std::pair<const char*, uint8_t> single[] = {
      {"hello.bin", RIG_MSG_HELLO},         {"sample.bin", RIG_MSG_SAMPLE}, {"command.bin", RIG_MSG_COMMAND},
      {"heartbeat.bin", RIG_MSG_HEARTBEAT}, {"fault.bin", RIG_MSG_FAULT},   {"safe.bin", RIG_MSG_SAFE},
      {"hello_request.bin", RIG_MSG_HELLO_REQUEST}, {"start.bin", RIG_MSG_START}};
  for (const auto& [name, type] : single) {
    SCOPED_TRACE(name);
    Bytes bytes = read(name);
    rig_decoder d;
    rig_decoder_init(&d);
    Fed r = feed(d, bytes);
    ASSERT_EQ(r.messages.size(), 1u);
    EXPECT_EQ(r.messages[0].type, type);
    EXPECT_EQ(encode(r.messages[0]), bytes);
  }
  // the stream: SAMPLE, garbage, COMMAND, garbage glued to a FAULT (lost), START
  rig_decoder d;
  rig_decoder_init(&d);
  Fed r = feed(d, read("stream.bin"));
  ASSERT_EQ(r.messages.size(), 3u);
  EXPECT_EQ(r.messages[0].type, RIG_MSG_SAMPLE);
  EXPECT_EQ(r.messages[1].type, RIG_MSG_COMMAND);
  EXPECT_EQ(r.messages[2].type, RIG_MSG_START);
  EXPECT_EQ(r.dropped, 3);
}
