/* The wire protocol between the lab server and a rig (firmware or emulator): one codec, in C99,
 * compiled into the server (x86-64, g++/clang) and into the AVR firmware (avr-gcc). It allocates
 * nothing and uses no library beyond <stdint.h>, <stddef.h> and <string.h>.
 *
 * A frame on the wire is COBS(payload) followed by one 0x00 delimiter byte. The payload is
 *   version (u8, RIG_PROTOCOL_VERSION) | type (u8, rig_msg_type) | body | CRC-16 (u16)
 * with the CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor) of the
 * version, type and body bytes. Multi-byte fields are little-endian; floats are IEEE-754
 * binary32. A receiver resynchronizes at the next 0x00 after any garbage. docs/rig-protocol.md
 * gives every message's layout byte by byte.
 */
#ifndef MAGLEV_RIG_PROTOCOL_H
#define MAGLEV_RIG_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define RIG_PROTOCOL_VERSION 1u
#define RIG_ID_LEN 16u          /* rig id and preset: at most 16 bytes, NUL-padded on the wire */
#define RIG_FAULT_DETAIL_LEN 32u
#define RIG_MAX_PAYLOAD 96u     /* version + type + largest body + CRC, with room to spare */
/* COBS adds one byte per 254 and one in front; plus the delimiter */
#define RIG_MAX_FRAME (RIG_MAX_PAYLOAD + RIG_MAX_PAYLOAD / 254u + 2u)

typedef enum {
  RIG_MSG_HELLO = 0x01,          /* rig → server: who the rig is (answer to HELLO_REQUEST, and at boot) */
  RIG_MSG_SAMPLE = 0x02,         /* rig → server: one sample */
  RIG_MSG_COMMAND = 0x03,        /* server → rig: the command answering one sample */
  RIG_MSG_HEARTBEAT = 0x04,      /* either way: alive while not sampling */
  RIG_MSG_FAULT = 0x05,          /* rig → server: the rig went safe, and why */
  RIG_MSG_SAFE = 0x06,           /* server → rig: stop sampling, output zero now */
  RIG_MSG_HELLO_REQUEST = 0x07,  /* server → rig: send HELLO */
  RIG_MSG_START = 0x08           /* server → rig: start sampling (arms the command watchdog) */
} rig_msg_type;

typedef enum {
  RIG_FAULT_NONE = 0,
  RIG_FAULT_WATCHDOG = 1,        /* no valid command within the watchdog time */
  RIG_FAULT_COMMAND_RANGE = 2,   /* a command outside the declared range (it was not applied) */
  RIG_FAULT_SENSOR_RANGE = 3,    /* the measurement left the sensor's range */
  RIG_FAULT_SAFE_REQUESTED = 4,  /* the server asked for the safe state */
  RIG_FAULT_OVERRUN = 5,         /* the rig missed its own sample period */
  RIG_FAULT_INTERNAL = 6
} rig_fault_code;

/* sample flags */
#define RIG_SAMPLE_OUTPUT_ZERO 0x01u     /* the output is zero (watchdog or safe state) */
#define RIG_SAMPLE_COMMAND_CLAMPED 0x02u /* the last command was clamped by the rig */

typedef struct {
  char rig_id[RIG_ID_LEN + 1];   /* NUL-terminated */
  char preset[RIG_ID_LEN + 1];   /* a preset of PLANTS.md: "cauca-lowcost", ... */
  uint8_t fw_major, fw_minor, fw_patch;
  uint32_t sample_period_us;
  float command_min, command_max; /* the rig's command range, in the preset's input unit */
  float command_rate_max;         /* largest |Δcommand| per second; 0: no rate limit */
  uint16_t watchdog_ms;           /* no valid command for this long → output zero, FAULT */
  float cal_gain, cal_offset;     /* gap_m = cal_gain * raw_gap + cal_offset */
} rig_hello;

typedef struct {
  uint32_t seq;                   /* counts from 0 at START, one per sample period */
  uint32_t rig_time_us;           /* the rig's clock (wraps) */
  uint16_t raw_gap;               /* ADC counts */
  uint16_t raw_current;           /* ADC counts; 0xFFFF when the rig has no current sensor */
  float gap_m;                    /* calibrated */
  float current_a;                /* calibrated; NaN when none */
  uint8_t flags;                  /* RIG_SAMPLE_* */
} rig_sample;

typedef struct {
  uint32_t seq;                   /* the sample this command answers */
  float value;                    /* in the preset's input unit */
} rig_command;

typedef struct {
  uint32_t seq;
} rig_heartbeat;

typedef struct {
  uint8_t code;                   /* rig_fault_code */
  char detail[RIG_FAULT_DETAIL_LEN + 1]; /* NUL-terminated, human-readable */
} rig_fault;

typedef struct {
  uint8_t reason;                 /* rig_fault_code the server saw (SAFE_REQUESTED for a normal end) */
} rig_safe;

typedef struct {
  uint32_t sample_period_us;      /* 0: the rig's own from HELLO */
  uint16_t watchdog_ms;           /* 0: the rig's own */
} rig_start;

typedef struct {
  uint8_t type;                   /* rig_msg_type */
  union {
    rig_hello hello;
    rig_sample sample;
    rig_command command;
    rig_heartbeat heartbeat;
    rig_fault fault;
    rig_safe safe;
    rig_start start;
  } u;
} rig_message;

/* Encodes one message as a complete frame (COBS and the trailing 0x00) into out.
 * Returns the frame's length, or 0 when the type is unknown or cap is too small. */
size_t rig_encode(const rig_message* message, uint8_t* out, size_t cap);

/* Statistics a decoder keeps (they only grow). */
typedef struct {
  uint32_t frames_ok;
  uint32_t crc_errors;            /* the CRC did not match */
  uint32_t framing_errors;        /* bad COBS, too long, too short, wrong length for the type,
                                     non-zero padding after a string's NUL */
  uint32_t version_errors;        /* a version other than RIG_PROTOCOL_VERSION */
  uint32_t unknown_types;
  uint32_t bytes_discarded;       /* bytes of frames that were dropped, their 0x00 included */
} rig_decoder_stats;

typedef struct {
  uint8_t buf[RIG_MAX_FRAME];
  size_t len;
  uint8_t overflow;               /* the current frame is too long: drop it at its delimiter */
  rig_decoder_stats stats;
} rig_decoder;

typedef enum {
  RIG_DECODE_MORE = 0,            /* no message yet: feed more bytes */
  RIG_DECODE_MESSAGE = 1,         /* *out holds a decoded message */
  RIG_DECODE_DROPPED = -1         /* a frame ended and was dropped (see stats for why) */
} rig_decode_result;

void rig_decoder_init(rig_decoder* decoder);
/* Feeds one byte. A complete, valid frame fills *out and returns RIG_DECODE_MESSAGE; a dropped
 * frame leaves *out untouched. An empty frame (0x00 right after 0x00) is ignored: MORE. */
rig_decode_result rig_decoder_feed(rig_decoder* decoder, uint8_t byte, rig_message* out);

/* Decodes one payload (after COBS decoding: version, type, body, CRC). Returns 1 on success
 * (counted in frames_ok), 0 on any error (counted in its counter) when stats is not NULL.
 * Checks in this order: length >= 4, CRC, version, type, body length, string padding. */
int rig_decode_payload(const uint8_t* payload, size_t len, rig_message* out, rig_decoder_stats* stats);

uint16_t rig_crc16(const uint8_t* data, size_t len);
const char* rig_fault_name(uint8_t code);
const char* rig_msg_name(uint8_t type);

#ifdef __cplusplus
}
#endif

#endif
