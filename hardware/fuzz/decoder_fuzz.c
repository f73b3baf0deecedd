/* libFuzzer target for the rig decoder (hardware/protocol/rig_protocol.c).
 *
 * Every input byte goes through rig_decoder_feed. For every decoded message:
 *   - re-encoding it must give back exactly the frame it came from (the decoder accepts only
 *     canonical frames: strict COBS, exact body lengths, zero string padding);
 *   - that frame, fed to a fresh decoder, must give one message that re-encodes identically.
 * And the decoder's statistics must account for every byte up to the last delimiter. The input is
 * also taken as a payload whose CRC is made right, so that the checks behind the CRC are reached.
 * Any
 * mismatch aborts (libFuzzer reports a crash and exits non-zero); address and undefined-behaviour
 * sanitizers catch the rest. Built with clang in the fuzz tree (fuzz/CMakeLists.txt).
 *
 * The planted bug (fuzz/fuzz_common.h): with MAGLEV_FUZZ_PLANT=1 in the environment, a SAMPLE of
 * seq 0x00C0FFEE reads past a heap buffer; rig_decoder_fuzz_finds_the_planted_bug expects it. */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "rig_protocol.h"

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

static void check(int ok) {
  if (!ok) abort();
}

static void planted_bug_if(const rig_message* m) {
  static int planted = -1;
  if (planted < 0) planted = getenv("MAGLEV_FUZZ_PLANT") != NULL;
  if (planted && m->type == RIG_MSG_SAMPLE && m->u.sample.seq == 0x00C0FFEEu) {
    char* buffer = (char*)malloc(16);
    volatile char* p = buffer;
    fprintf(stderr, "planted bug reached: reading past a buffer\n");
    fprintf(stderr, "%d\n", (int)p[16]);
    free(buffer);
  }
}

static void check_round_trip(const rig_message* m, const uint8_t* frame, size_t frame_len) {
  uint8_t again[RIG_MAX_FRAME];
  uint8_t twice[RIG_MAX_FRAME];
  size_t n = rig_encode(m, again, sizeof again);
  size_t i, n2;
  rig_decoder fresh;
  rig_message back;
  int got = 0;
  check(n == frame_len);
  check(memcmp(again, frame, n) == 0);
  rig_decoder_init(&fresh);
  for (i = 0; i < n; ++i) {
    rig_decode_result r = rig_decoder_feed(&fresh, again[i], &back);
    check(r != RIG_DECODE_DROPPED);
    if (r == RIG_DECODE_MESSAGE) {
      check(i == n - 1);
      ++got;
    }
  }
  check(got == 1);
  check(back.type == m->type);
  n2 = rig_encode(&back, twice, sizeof twice);
  check(n2 == n && memcmp(twice, again, n) == 0);
  /* the strings are terminated within their arrays */
  if (back.type == RIG_MSG_HELLO) {
    check(memchr(back.u.hello.rig_id, 0, sizeof back.u.hello.rig_id) != NULL);
    check(memchr(back.u.hello.preset, 0, sizeof back.u.hello.preset) != NULL);
  } else if (back.type == RIG_MSG_FAULT) {
    check(memchr(back.u.fault.detail, 0, sizeof back.u.fault.detail) != NULL);
  }
}

/* COBS, written independently of the codec's: frame = COBS(in) + 0x00. Returns its length. */
static size_t cobs_frame(const uint8_t* in, size_t len, uint8_t* out) {
  size_t code_at = 0, o = 1, i;
  uint8_t code = 1;
  for (i = 0; i < len; ++i) {
    if (in[i] == 0u) {
      out[code_at] = code;
      code_at = o++;
      code = 1;
    } else {
      out[o++] = in[i];
      ++code;
    }
  }
  out[code_at] = code;
  out[o++] = 0u;
  return o;
}

/* The input as version|type|body with a correct CRC appended, framed and decoded: this reaches
 * the checks behind the CRC (version, type, length, string padding) at once. */
static void fuzz_with_valid_crc(const uint8_t* data, size_t size) {
  uint8_t payload[RIG_MAX_PAYLOAD];
  uint8_t frame[RIG_MAX_PAYLOAD + 2u];
  size_t n, i;
  uint16_t crc;
  rig_decoder d;
  int got = 0;
  if (size < 2u || size + 2u > RIG_MAX_PAYLOAD) return;
  memcpy(payload, data, size);
  crc = rig_crc16(payload, size);
  payload[size] = (uint8_t)(crc & 0xFFu);
  payload[size + 1u] = (uint8_t)(crc >> 8);
  n = cobs_frame(payload, size + 2u, frame);
  rig_decoder_init(&d);
  for (i = 0; i < n; ++i) {
    rig_message m;
    rig_decode_result r = rig_decoder_feed(&d, frame[i], &m);
    if (r == RIG_DECODE_MESSAGE) {
      check(i == n - 1u);
      planted_bug_if(&m);
      check_round_trip(&m, frame, n);
      ++got;
    }
  }
  check(d.stats.crc_errors == 0u);
  check(got == (int)d.stats.frames_ok);
}

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  rig_decoder d;
  uint8_t frame[RIG_MAX_FRAME + 1];
  size_t frame_len = 0; /* bytes of the current frame (without its delimiter), as they came */
  size_t i;
  uint32_t ok_bytes = 0, empty = 0, ended = 0, messages = 0, dropped = 0;
  uint32_t consumed = 0; /* bytes up to and including the last delimiter */
  rig_decoder_init(&d);
  for (i = 0; i < size; ++i) {
    rig_message m;
    uint8_t b = data[i];
    rig_decode_result r = rig_decoder_feed(&d, b, &m);
    if (b != 0u) {
      if (frame_len < sizeof frame) frame[frame_len] = b;
      ++frame_len;
      check(r == RIG_DECODE_MORE);
      continue;
    }
    consumed = (uint32_t)(i + 1u);
    if (frame_len == 0u) {
      ++empty;
      check(r == RIG_DECODE_MORE);
    } else {
      ++ended;
      if (r == RIG_DECODE_MESSAGE) {
        check(frame_len + 1u <= sizeof frame);
        frame[frame_len] = 0u;
        check_round_trip(&m, frame, frame_len + 1u);
        ok_bytes += (uint32_t)(frame_len + 1u);
        ++messages;
      } else {
        check(r == RIG_DECODE_DROPPED);
        ++dropped;
      }
    }
    frame_len = 0;
  }
  check(d.stats.frames_ok == messages);
  check(d.stats.crc_errors + d.stats.framing_errors + d.stats.version_errors + d.stats.unknown_types == dropped);
  check(messages + dropped == ended);
  /* an unfinished over-long frame has already counted its bytes past the buffer as discarded */
  {
    uint32_t pending_overflow = frame_len > RIG_MAX_FRAME ? (uint32_t)(frame_len - RIG_MAX_FRAME) : 0u;
    check(ok_bytes + d.stats.bytes_discarded + empty == consumed + pending_overflow);
  }

  fuzz_with_valid_crc(data, size);

  /* the input as one payload, too (no crash, and a success must re-encode) */
  if (size <= RIG_MAX_PAYLOAD) {
    rig_message m;
    rig_decoder_stats st;
    memset(&st, 0, sizeof st);
    if (rig_decode_payload(data, size, &m, &st)) {
      uint8_t enc[RIG_MAX_FRAME];
      check(rig_encode(&m, enc, sizeof enc) > 0u);
      check(st.frames_ok == 1u);
    } else {
      check(st.frames_ok == 0u);
      check(st.crc_errors + st.framing_errors + st.version_errors + st.unknown_types == 1u);
    }
  }
  return 0;
}
