/* The rig's state machine (see rig_logic.h and docs/rig-protocol.md, "Session"). No hardware
 * access here: the AVR main and the host tests share this file. */
#include "rig_logic.h"

#include <math.h>
#include <string.h>

static void out_clear(rig_logic_out* out) { out->count = 0; }

static rig_message* out_push(rig_logic_out* out) {
  rig_message* m;
  if (out->count >= RIG_LOGIC_MAX_OUT) return NULL;
  m = &out->msg[out->count++];
  memset(m, 0, sizeof *m);
  return m;
}

static void copy_str(char* dst, const char* src, size_t cap) {
  size_t i = 0;
  if (src != NULL) {
    for (; i < cap && src[i] != '\0'; ++i) dst[i] = src[i];
  }
  for (; i <= cap; ++i) dst[i] = '\0';
}

static void go_idle(rig_logic* l, uint32_t now_us) {
  l->running = 0;
  l->have_command = 0;
  l->target = 0.0f;
  l->output = 0.0f;
  l->clamped = 0;
  l->last_heartbeat_us = now_us; /* the first heartbeat follows one heartbeat period later */
}

static void push_fault(rig_logic_out* out, uint8_t code, const char* detail) {
  rig_message* m = out_push(out);
  if (m == NULL) return;
  m->type = RIG_MSG_FAULT;
  m->u.fault.code = code;
  copy_str(m->u.fault.detail, detail, RIG_FAULT_DETAIL_LEN);
}

void rig_logic_init(rig_logic* logic, const rig_logic_config* config, uint32_t now_us) {
  memset(logic, 0, sizeof *logic);
  logic->cfg = *config;
  logic->period_us = config->sample_period_us;
  logic->watchdog_ms = config->watchdog_ms;
  go_idle(logic, now_us);
}

void rig_logic_hello(const rig_logic* logic, rig_message* out) {
  const rig_logic_config* c = &logic->cfg;
  memset(out, 0, sizeof *out);
  out->type = RIG_MSG_HELLO;
  copy_str(out->u.hello.rig_id, c->rig_id, RIG_ID_LEN);
  copy_str(out->u.hello.preset, c->preset, RIG_ID_LEN);
  out->u.hello.fw_major = c->fw_major;
  out->u.hello.fw_minor = c->fw_minor;
  out->u.hello.fw_patch = c->fw_patch;
  out->u.hello.sample_period_us = c->sample_period_us;
  out->u.hello.command_min = c->command_min;
  out->u.hello.command_max = c->command_max;
  out->u.hello.command_rate_max = c->command_rate_max;
  out->u.hello.watchdog_ms = c->watchdog_ms;
  out->u.hello.cal_gain = c->cal_gain;
  out->u.hello.cal_offset = c->cal_offset;
}

static void fault(rig_logic* l, uint8_t code, const char* detail, uint32_t now_us, rig_logic_out* out) {
  go_idle(l, now_us);
  push_fault(out, code, detail);
}

void rig_logic_fault(rig_logic* logic, uint8_t code, const char* detail, uint32_t now_us, rig_logic_out* out) {
  out_clear(out);
  fault(logic, code, detail, now_us, out);
}

static void on_start(rig_logic* l, const rig_start* s, uint32_t now_us, rig_logic_out* out) {
  uint32_t period = s->sample_period_us != 0u ? s->sample_period_us : l->cfg.sample_period_us;
  uint16_t watchdog = s->watchdog_ms != 0u ? s->watchdog_ms : l->cfg.watchdog_ms;
  go_idle(l, now_us);
  if (period < l->cfg.period_min_us || period > l->cfg.period_max_us) {
    push_fault(out, RIG_FAULT_INTERNAL, "START: period not supported");
    return;
  }
  l->period_us = period;
  l->watchdog_ms = watchdog;
  l->next_seq = 0;
  l->last_valid_us = now_us;
  l->running = 1;
}

/* 1 when a is later than b in the wrapping sequence space */
static int seq_after(uint32_t a, uint32_t b) { return (a - b) != 0u && (a - b) < 0x80000000u; }

static void on_command(rig_logic* l, const rig_command* c, uint32_t now_us, rig_logic_out* out) {
  float v = c->value;
  if (!l->running) return;                  /* between runs: late answers are ignored */
  if (l->next_seq == 0u) return;            /* no sample sent yet: it answers nothing of this run */
  if (!seq_after(l->next_seq, c->seq)) return; /* answers a sample not sent yet */
  if (l->have_command && !seq_after(c->seq, l->command_seq)) return; /* not newer than the applied one */
  if (isnan(v) || v < l->cfg.command_min || v > l->cfg.command_max) {
    fault(l, RIG_FAULT_COMMAND_RANGE, "command out of range", now_us, out);
    return;
  }
  l->have_command = 1;
  l->command_seq = c->seq;
  l->target = v;
  l->last_valid_us = now_us;
  if (l->cfg.command_rate_max <= 0.0f) l->output = v; /* no rate limit: applied at once */
}

void rig_logic_on_message(rig_logic* logic, const rig_message* in, uint32_t now_us, rig_logic_out* out) {
  out_clear(out);
  switch (in->type) {
    case RIG_MSG_HELLO_REQUEST: {
      rig_message* m = out_push(out);
      if (m != NULL) rig_logic_hello(logic, m);
      break;
    }
    case RIG_MSG_START: on_start(logic, &in->u.start, now_us, out); break;
    case RIG_MSG_COMMAND: on_command(logic, &in->u.command, now_us, out); break;
    case RIG_MSG_SAFE:
      go_idle(logic, now_us);
      push_fault(out, RIG_FAULT_SAFE_REQUESTED, rig_fault_name(in->u.safe.reason));
      break;
    default: /* HEARTBEAT from the server, and messages only a rig sends: nothing to do */
      break;
  }
}

void rig_logic_on_sample(rig_logic* logic, uint16_t raw_gap, uint32_t now_us, rig_logic_out* out) {
  rig_message* m;
  out_clear(out);
  if (!logic->running) return;
  if (raw_gap < logic->cfg.raw_gap_min || raw_gap > logic->cfg.raw_gap_max) {
    fault(logic, RIG_FAULT_SENSOR_RANGE, "gap sensor out of range", now_us, out);
    return;
  }
  if (logic->have_command && logic->cfg.command_rate_max > 0.0f) {
    float step = logic->cfg.command_rate_max * (float)logic->period_us * 1e-6f;
    float d = logic->target - logic->output;
    logic->clamped = 0;
    if (d > step) {
      logic->output += step;
      logic->clamped = 1;
    } else if (d < -step) {
      logic->output -= step;
      logic->clamped = 1;
    } else {
      logic->output = logic->target;
    }
  }
  m = out_push(out);
  if (m == NULL) return;
  m->type = RIG_MSG_SAMPLE;
  m->u.sample.seq = logic->next_seq++;
  m->u.sample.rig_time_us = now_us;
  m->u.sample.raw_gap = raw_gap;
  m->u.sample.raw_current = 0xFFFFu;       /* seed 000 has no current sensor */
  m->u.sample.gap_m = logic->cfg.cal_gain * (float)raw_gap + logic->cfg.cal_offset;
  m->u.sample.current_a = NAN;
  m->u.sample.flags = (uint8_t)((logic->have_command ? 0u : RIG_SAMPLE_OUTPUT_ZERO) |
                                (logic->clamped ? RIG_SAMPLE_COMMAND_CLAMPED : 0u));
}

void rig_logic_poll(rig_logic* logic, uint32_t now_us, rig_logic_out* out) {
  out_clear(out);
  if (logic->running) {
    if (now_us - logic->last_valid_us >= (uint32_t)logic->watchdog_ms * 1000u) {
      fault(logic, RIG_FAULT_WATCHDOG, "no valid command in watchdog_ms", now_us, out);
    }
    return;
  }
  if (now_us - logic->last_heartbeat_us >= (uint32_t)logic->cfg.heartbeat_ms * 1000u) {
    rig_message* m = out_push(out);
    logic->last_heartbeat_us = now_us;
    if (m == NULL) return;
    m->type = RIG_MSG_HEARTBEAT;
    m->u.heartbeat.seq = logic->heartbeat_seq++;
  }
}
