/* The rig's state machine, without hardware: what the firmware does with each received message,
 * each sample period and the passing of time (command watchdog, heartbeat, range checks).
 * main.c (AVR) feeds it from the UART, Timer1 and the ADC and applies rig_logic.output to the
 * PWM; tests/hardware/protocol/firmware_logic_test.cpp drives it on the host.
 *
 * Time is a free-running microsecond clock (uint32_t, wraps after ~71 minutes; every
 * comparison is done on differences, so the wrap is harmless). Plain C99, no allocation. */
#ifndef MAGLEV_RIG_LOGIC_H
#define MAGLEV_RIG_LOGIC_H

#include <stdint.h>

#include "rig_protocol.h"

#ifdef __cplusplus
extern "C" {
#endif

#define RIG_LOGIC_MAX_OUT 2u            /* messages one call can produce */

typedef struct {
  const char* rig_id;                   /* at most RIG_ID_LEN bytes are sent */
  const char* preset;
  uint8_t fw_major, fw_minor, fw_patch;
  uint32_t sample_period_us;            /* the default period (START with 0 uses it) */
  uint32_t period_min_us, period_max_us; /* the periods START may ask for */
  float command_min, command_max;       /* a command outside [min, max] (or NaN) is refused */
  float command_rate_max;               /* per second; 0: no rate limit */
  uint16_t watchdog_ms;                 /* the default watchdog (START with 0 uses it) */
  uint16_t heartbeat_ms;                /* HEARTBEAT period while idle */
  uint16_t raw_gap_min, raw_gap_max;    /* ADC counts outside this → FAULT(SENSOR_RANGE) */
  float cal_gain, cal_offset;           /* gap_m = cal_gain * raw_gap + cal_offset */
} rig_logic_config;

typedef struct {
  rig_logic_config cfg;
  uint8_t running;                      /* sampling (between START and a fault/SAFE) */
  uint32_t period_us;                   /* the period of this run */
  uint16_t watchdog_ms;                 /* the watchdog of this run */
  uint32_t next_seq;                    /* the seq of the next SAMPLE */
  uint8_t have_command;                 /* a valid command was applied in this run */
  uint32_t command_seq;                 /* the seq of the command applied last */
  float target;                         /* the newest valid command */
  float output;                         /* what the actuator gets: 0 unless running and commanded */
  uint8_t clamped;                      /* the rate limit held the output back at the last sample */
  uint32_t last_valid_us;               /* when the last valid command arrived (or START) */
  uint32_t last_heartbeat_us;
  uint32_t heartbeat_seq;
} rig_logic;

/* Messages to send back, in order. */
typedef struct {
  rig_message msg[RIG_LOGIC_MAX_OUT];
  uint8_t count;
} rig_logic_out;

void rig_logic_init(rig_logic* logic, const rig_logic_config* config, uint32_t now_us);
/* The HELLO describing this rig (sent at boot and in answer to HELLO_REQUEST). */
void rig_logic_hello(const rig_logic* logic, rig_message* out);
/* One received message. */
void rig_logic_on_message(rig_logic* logic, const rig_message* in, uint32_t now_us, rig_logic_out* out);
/* One sample period elapsed (call only while logic->running): builds the SAMPLE of raw_gap,
 * or a FAULT when the sensor is out of range; updates logic->output (rate limit). */
void rig_logic_on_sample(rig_logic* logic, uint16_t raw_gap, uint32_t now_us, rig_logic_out* out);
/* Time passes (call often, e.g. every main-loop turn): the command watchdog while running,
 * the heartbeat while idle. */
void rig_logic_poll(rig_logic* logic, uint32_t now_us, rig_logic_out* out);
/* Goes safe on the rig's own initiative (e.g. OVERRUN): output zero, stop, FAULT(code, detail). */
void rig_logic_fault(rig_logic* logic, uint8_t code, const char* detail, uint32_t now_us, rig_logic_out* out);

#ifdef __cplusplus
}
#endif

#endif
