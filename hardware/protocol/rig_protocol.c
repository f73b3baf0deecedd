/* The rig wire protocol codec (see rig_protocol.h and docs/rig-protocol.md).
 *
 * Portable C99: compiled by gcc/g++/clang on the server side and by avr-gcc into the ATmega2560
 * firmware. No allocation, no stdio; every field is packed and unpacked byte by byte
 * (little-endian), floats through their IEEE-754 bit pattern. */
#include "rig_protocol.h"

#include <string.h>

/* float must be IEEE-754 binary32 (it is on x86-64 and on avr-gcc, where double is 32-bit too) */
typedef char rig_assert_float_is_32_bit[(sizeof(float) == 4u) ? 1 : -1];

/* Body lengths (bytes between the type byte and the CRC); docs/rig-protocol.md lists the
 * fields. */
#define RIG_BODY_HELLO 61u
#define RIG_BODY_SAMPLE 21u
#define RIG_BODY_COMMAND 8u
#define RIG_BODY_HEARTBEAT 4u
#define RIG_BODY_FAULT 33u
#define RIG_BODY_SAFE 1u
#define RIG_BODY_HELLO_REQUEST 0u
#define RIG_BODY_START 6u

#define RIG_HEADER_LEN 2u /* version, type */
#define RIG_CRC_LEN 2u

typedef char rig_assert_payload_fits[(RIG_HEADER_LEN + RIG_BODY_HELLO + RIG_CRC_LEN <= RIG_MAX_PAYLOAD) ? 1 : -1];

/* The body length of a type, or -1 for an unknown type. */
static int body_length(uint8_t type) {
  switch (type) {
    case RIG_MSG_HELLO: return (int)RIG_BODY_HELLO;
    case RIG_MSG_SAMPLE: return (int)RIG_BODY_SAMPLE;
    case RIG_MSG_COMMAND: return (int)RIG_BODY_COMMAND;
    case RIG_MSG_HEARTBEAT: return (int)RIG_BODY_HEARTBEAT;
    case RIG_MSG_FAULT: return (int)RIG_BODY_FAULT;
    case RIG_MSG_SAFE: return (int)RIG_BODY_SAFE;
    case RIG_MSG_HELLO_REQUEST: return (int)RIG_BODY_HELLO_REQUEST;
    case RIG_MSG_START: return (int)RIG_BODY_START;
    default: return -1;
  }
}

uint16_t rig_crc16(const uint8_t* data, size_t len) {
  uint16_t crc = 0xFFFFu;
  size_t i;
  for (i = 0; i < len; ++i) {
    uint8_t bit;
    crc = (uint16_t)(crc ^ (uint16_t)((uint16_t)data[i] << 8));
    for (bit = 0; bit < 8u; ++bit) {
      if (crc & 0x8000u) {
        crc = (uint16_t)((uint16_t)(crc << 1) ^ 0x1021u);
      } else {
        crc = (uint16_t)(crc << 1);
      }
    }
  }
  return crc;
}

/* ---- little-endian packing ---- */

static void put_u16(uint8_t* p, uint16_t v) {
  p[0] = (uint8_t)(v & 0xFFu);
  p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t* p, uint32_t v) {
  p[0] = (uint8_t)(v & 0xFFu);
  p[1] = (uint8_t)((v >> 8) & 0xFFu);
  p[2] = (uint8_t)((v >> 16) & 0xFFu);
  p[3] = (uint8_t)(v >> 24);
}

static void put_f32(uint8_t* p, float f) {
  uint32_t bits;
  memcpy(&bits, &f, sizeof bits); /* the bit pattern; NaN payloads are kept */
  put_u32(p, bits);
}

static uint16_t get_u16(const uint8_t* p) { return (uint16_t)((uint16_t)p[0] | (uint16_t)((uint16_t)p[1] << 8)); }

static uint32_t get_u32(const uint8_t* p) {
  return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static float get_f32(const uint8_t* p) {
  uint32_t bits = get_u32(p);
  float f;
  memcpy(&f, &bits, sizeof f);
  return f;
}

/* A NUL-padded fixed-length field: at most len bytes of s, up to its first NUL, then zeros. */
static void put_str(uint8_t* p, const char* s, size_t len) {
  size_t i = 0;
  for (; i < len && s[i] != '\0'; ++i) p[i] = (uint8_t)s[i];
  for (; i < len; ++i) p[i] = 0u;
}

/* 1 when the field is well formed: after the first NUL, only NULs (so that every accepted frame
 * re-encodes to the same bytes). */
static int str_ok(const uint8_t* p, size_t len) {
  size_t i = 0;
  while (i < len && p[i] != 0u) ++i;
  for (; i < len; ++i) {
    if (p[i] != 0u) return 0;
  }
  return 1;
}

static void get_str(char* s, const uint8_t* p, size_t len) {
  size_t i;
  for (i = 0; i < len; ++i) s[i] = (char)p[i];
  s[len] = '\0';
}

/* ---- bodies ---- */

static void pack_body(const rig_message* m, uint8_t* b) {
  switch (m->type) {
    case RIG_MSG_HELLO: {
      const rig_hello* h = &m->u.hello;
      put_str(b + 0, h->rig_id, RIG_ID_LEN);
      put_str(b + 16, h->preset, RIG_ID_LEN);
      b[32] = h->fw_major;
      b[33] = h->fw_minor;
      b[34] = h->fw_patch;
      put_u32(b + 35, h->sample_period_us);
      put_f32(b + 39, h->command_min);
      put_f32(b + 43, h->command_max);
      put_f32(b + 47, h->command_rate_max);
      put_u16(b + 51, h->watchdog_ms);
      put_f32(b + 53, h->cal_gain);
      put_f32(b + 57, h->cal_offset);
      break;
    }
    case RIG_MSG_SAMPLE: {
      const rig_sample* s = &m->u.sample;
      put_u32(b + 0, s->seq);
      put_u32(b + 4, s->rig_time_us);
      put_u16(b + 8, s->raw_gap);
      put_u16(b + 10, s->raw_current);
      put_f32(b + 12, s->gap_m);
      put_f32(b + 16, s->current_a);
      b[20] = s->flags;
      break;
    }
    case RIG_MSG_COMMAND:
      put_u32(b + 0, m->u.command.seq);
      put_f32(b + 4, m->u.command.value);
      break;
    case RIG_MSG_HEARTBEAT:
      put_u32(b + 0, m->u.heartbeat.seq);
      break;
    case RIG_MSG_FAULT:
      b[0] = m->u.fault.code;
      put_str(b + 1, m->u.fault.detail, RIG_FAULT_DETAIL_LEN);
      break;
    case RIG_MSG_SAFE:
      b[0] = m->u.safe.reason;
      break;
    case RIG_MSG_START:
      put_u32(b + 0, m->u.start.sample_period_us);
      put_u16(b + 4, m->u.start.watchdog_ms);
      break;
    default: /* HELLO_REQUEST: no body */
      break;
  }
}

/* 1 when the body's strings are well formed. */
static int body_ok(uint8_t type, const uint8_t* b) {
  switch (type) {
    case RIG_MSG_HELLO: return str_ok(b + 0, RIG_ID_LEN) && str_ok(b + 16, RIG_ID_LEN);
    case RIG_MSG_FAULT: return str_ok(b + 1, RIG_FAULT_DETAIL_LEN);
    default: return 1;
  }
}

static void unpack_body(uint8_t type, const uint8_t* b, rig_message* m) {
  m->type = type;
  switch (type) {
    case RIG_MSG_HELLO: {
      rig_hello* h = &m->u.hello;
      get_str(h->rig_id, b + 0, RIG_ID_LEN);
      get_str(h->preset, b + 16, RIG_ID_LEN);
      h->fw_major = b[32];
      h->fw_minor = b[33];
      h->fw_patch = b[34];
      h->sample_period_us = get_u32(b + 35);
      h->command_min = get_f32(b + 39);
      h->command_max = get_f32(b + 43);
      h->command_rate_max = get_f32(b + 47);
      h->watchdog_ms = get_u16(b + 51);
      h->cal_gain = get_f32(b + 53);
      h->cal_offset = get_f32(b + 57);
      break;
    }
    case RIG_MSG_SAMPLE: {
      rig_sample* s = &m->u.sample;
      s->seq = get_u32(b + 0);
      s->rig_time_us = get_u32(b + 4);
      s->raw_gap = get_u16(b + 8);
      s->raw_current = get_u16(b + 10);
      s->gap_m = get_f32(b + 12);
      s->current_a = get_f32(b + 16);
      s->flags = b[20];
      break;
    }
    case RIG_MSG_COMMAND:
      m->u.command.seq = get_u32(b + 0);
      m->u.command.value = get_f32(b + 4);
      break;
    case RIG_MSG_HEARTBEAT:
      m->u.heartbeat.seq = get_u32(b + 0);
      break;
    case RIG_MSG_FAULT:
      m->u.fault.code = b[0];
      get_str(m->u.fault.detail, b + 1, RIG_FAULT_DETAIL_LEN);
      break;
    case RIG_MSG_SAFE:
      m->u.safe.reason = b[0];
      break;
    case RIG_MSG_START:
      m->u.start.sample_period_us = get_u32(b + 0);
      m->u.start.watchdog_ms = get_u16(b + 4);
      break;
    default: /* HELLO_REQUEST */
      break;
  }
}

/* ---- COBS ---- */

/* COBS-encodes in[0..len) into out and appends the 0x00 delimiter. Returns the frame's length or
 * 0 when cap is too small. Blocks never reach 254 bytes here (len <= RIG_MAX_PAYLOAD), but the
 * general rule is kept. */
static size_t cobs_encode(const uint8_t* in, size_t len, uint8_t* out, size_t cap) {
  size_t code_at = 0;
  size_t o = 1;
  uint8_t code = 1;
  size_t i;
  if (cap < 2u) return 0;
  for (i = 0; i < len; ++i) {
    if (in[i] == 0u) {
      out[code_at] = code;
      code_at = o++;
      code = 1;
      if (o > cap) return 0;
    } else {
      if (o >= cap) return 0;
      out[o++] = in[i];
      ++code;
      if (code == 0xFFu && i + 1u < len) {
        out[code_at] = code;
        code_at = o++;
        code = 1;
        if (o > cap) return 0;
      }
    }
  }
  out[code_at] = code;
  if (o >= cap) return 0;
  out[o++] = 0u;
  return o;
}

/* Decodes a COBS frame (without its delimiter) into out. Returns the decoded length, or -1 when
 * the frame is malformed (a zero byte, a block past the end) or decodes to more than cap. */
static int cobs_decode(const uint8_t* in, size_t len, uint8_t* out, size_t cap) {
  size_t i = 0;
  size_t o = 0;
  while (i < len) {
    uint8_t code = in[i++];
    uint8_t k;
    if (code == 0u) return -1;
    if ((size_t)(code - 1u) > len - i) return -1;
    for (k = 1; k < code; ++k) {
      if (in[i] == 0u || o >= cap) return -1;
      out[o++] = in[i++];
    }
    if (code != 0xFFu && i < len) {
      if (o >= cap) return -1;
      out[o++] = 0u;
    }
  }
  return (int)o;
}

/* ---- public API ---- */

size_t rig_encode(const rig_message* message, uint8_t* out, size_t cap) {
  uint8_t payload[RIG_MAX_PAYLOAD];
  int body;
  size_t n;
  uint16_t crc;
  if (message == NULL || out == NULL) return 0;
  body = body_length(message->type);
  if (body < 0) return 0;
  payload[0] = (uint8_t)RIG_PROTOCOL_VERSION;
  payload[1] = message->type;
  pack_body(message, payload + RIG_HEADER_LEN);
  n = RIG_HEADER_LEN + (size_t)body;
  crc = rig_crc16(payload, n);
  put_u16(payload + n, crc);
  n += RIG_CRC_LEN;
  return cobs_encode(payload, n, out, cap);
}

int rig_decode_payload(const uint8_t* payload, size_t len, rig_message* out, rig_decoder_stats* stats) {
  int body;
  if (payload == NULL || len < RIG_HEADER_LEN + RIG_CRC_LEN) {
    if (stats) ++stats->framing_errors;
    return 0;
  }
  if (rig_crc16(payload, len - RIG_CRC_LEN) != get_u16(payload + len - RIG_CRC_LEN)) {
    if (stats) ++stats->crc_errors;
    return 0;
  }
  if (payload[0] != RIG_PROTOCOL_VERSION) {
    if (stats) ++stats->version_errors;
    return 0;
  }
  body = body_length(payload[1]);
  if (body < 0) {
    if (stats) ++stats->unknown_types;
    return 0;
  }
  if (len != RIG_HEADER_LEN + (size_t)body + RIG_CRC_LEN || !body_ok(payload[1], payload + RIG_HEADER_LEN)) {
    if (stats) ++stats->framing_errors;
    return 0;
  }
  if (out != NULL) unpack_body(payload[1], payload + RIG_HEADER_LEN, out);
  if (stats) ++stats->frames_ok;
  return 1;
}

void rig_decoder_init(rig_decoder* decoder) { memset(decoder, 0, sizeof *decoder); }

/* n bytes of the current frame (its stored bytes and its delimiter) were dropped */
static void add_discarded(rig_decoder* d, size_t n) { d->stats.bytes_discarded += (uint32_t)n; }

rig_decode_result rig_decoder_feed(rig_decoder* decoder, uint8_t byte, rig_message* out) {
  uint8_t payload[RIG_MAX_PAYLOAD];
  size_t frame_len;
  int n;
  if (byte != 0u) {
    if (decoder->len < sizeof decoder->buf) {
      decoder->buf[decoder->len++] = byte;
    } else {
      /* too long: the rest of the frame is counted as discarded right away */
      decoder->overflow = 1u;
      ++decoder->stats.bytes_discarded;
    }
    return RIG_DECODE_MORE;
  }
  /* the delimiter: the frame is complete */
  frame_len = decoder->len;
  decoder->len = 0;
  if (frame_len == 0u) return RIG_DECODE_MORE; /* an empty frame: ignored */
  if (decoder->overflow) {
    decoder->overflow = 0u;
    ++decoder->stats.framing_errors;
    add_discarded(decoder, frame_len + 1u);
    return RIG_DECODE_DROPPED;
  }
  n = cobs_decode(decoder->buf, frame_len, payload, sizeof payload);
  if (n < 0) {
    ++decoder->stats.framing_errors;
    add_discarded(decoder, frame_len + 1u);
    return RIG_DECODE_DROPPED;
  }
  if (!rig_decode_payload(payload, (size_t)n, out, &decoder->stats)) {
    add_discarded(decoder, frame_len + 1u);
    return RIG_DECODE_DROPPED;
  }
  return RIG_DECODE_MESSAGE;
}

const char* rig_fault_name(uint8_t code) {
  switch (code) {
    case RIG_FAULT_NONE: return "NONE";
    case RIG_FAULT_WATCHDOG: return "WATCHDOG";
    case RIG_FAULT_COMMAND_RANGE: return "COMMAND_RANGE";
    case RIG_FAULT_SENSOR_RANGE: return "SENSOR_RANGE";
    case RIG_FAULT_SAFE_REQUESTED: return "SAFE_REQUESTED";
    case RIG_FAULT_OVERRUN: return "OVERRUN";
    case RIG_FAULT_INTERNAL: return "INTERNAL";
    default: return "UNKNOWN";
  }
}

const char* rig_msg_name(uint8_t type) {
  switch (type) {
    case RIG_MSG_HELLO: return "HELLO";
    case RIG_MSG_SAMPLE: return "SAMPLE";
    case RIG_MSG_COMMAND: return "COMMAND";
    case RIG_MSG_HEARTBEAT: return "HEARTBEAT";
    case RIG_MSG_FAULT: return "FAULT";
    case RIG_MSG_SAFE: return "SAFE";
    case RIG_MSG_HELLO_REQUEST: return "HELLO_REQUEST";
    case RIG_MSG_START: return "START";
    default: return "UNKNOWN";
  }
}
