/* Writes the fuzzer's seed corpus (hardware/fuzz/corpus/, committed): one valid frame of each
 * message type, the worked example of docs/rig-protocol.md, and a short stream of frames with
 * garbage between them. Run once by hand when the protocol changes:
 *   cc -std=c99 -I../protocol make_corpus.c ../protocol/rig_protocol.c -o /tmp/make_corpus &&
 *   /tmp/make_corpus corpus
 * tests/hardware/protocol checks that every file still decodes (RigFuzzCorpus). */
#include <stdio.h>
#include <string.h>

#include "rig_protocol.h"

static int write_file(const char* dir, const char* name, const uint8_t* bytes, size_t n) {
  char path[512];
  FILE* f;
  snprintf(path, sizeof path, "%s/%s", dir, name);
  f = fopen(path, "wb");
  if (f == NULL || fwrite(bytes, 1, n, f) != n) return 1;
  return fclose(f) != 0;
}

static size_t frame_of(rig_message* m, uint8_t* out) { return rig_encode(m, out, RIG_MAX_FRAME); }

int main(int argc, char** argv) {
  const char* dir = argc > 1 ? argv[1] : "corpus";
  rig_message m;
  uint8_t f[RIG_MAX_FRAME];
  uint8_t stream[512];
  size_t n, s = 0;
  int err = 0;
  static const uint8_t garbage[] = {0x13, 0x37, 0x00, 0x00, 0xFF, 0x02, 0x00};

  memset(&m, 0, sizeof m);
  m.type = RIG_MSG_HELLO;
  strcpy(m.u.hello.rig_id, "seed000-mega");
  strcpy(m.u.hello.preset, "cauca-lowcost");
  m.u.hello.fw_minor = 1;
  m.u.hello.sample_period_us = 1000;
  m.u.hello.command_max = 1.0f;
  m.u.hello.watchdog_ms = 50;
  m.u.hello.cal_gain = -8.75e-6f;
  m.u.hello.cal_offset = 0.008875f;
  n = frame_of(&m, f);
  err |= write_file(dir, "hello.bin", f, n);

  memset(&m, 0, sizeof m);
  m.type = RIG_MSG_SAMPLE;
  m.u.sample.seq = 7;
  m.u.sample.rig_time_us = 123456;
  m.u.sample.raw_gap = 512;
  m.u.sample.raw_current = 0xFFFF;
  m.u.sample.gap_m = 0.0044f;
  m.u.sample.current_a = 0.0f; /* NaN is spelled by its bits below */
  {
    uint32_t nan_bits = 0x7FC00000u;
    memcpy(&m.u.sample.current_a, &nan_bits, sizeof nan_bits);
  }
  n = frame_of(&m, f);
  err |= write_file(dir, "sample.bin", f, n);
  memcpy(stream + s, f, n);
  s += n;
  memcpy(stream + s, garbage, sizeof garbage);
  s += sizeof garbage;

  memset(&m, 0, sizeof m);
  m.type = RIG_MSG_COMMAND;
  m.u.command.seq = 1;
  m.u.command.value = 0.5f;
  n = frame_of(&m, f);
  err |= write_file(dir, "command.bin", f, n); /* the worked example */
  memcpy(stream + s, f, n);
  s += n;

  memset(&m, 0, sizeof m);
  m.type = RIG_MSG_HEARTBEAT;
  m.u.heartbeat.seq = 0xFFFFFFFFu;
  n = frame_of(&m, f);
  err |= write_file(dir, "heartbeat.bin", f, n);

  memset(&m, 0, sizeof m);
  m.type = RIG_MSG_FAULT;
  m.u.fault.code = RIG_FAULT_WATCHDOG;
  strcpy(m.u.fault.detail, "no valid command in watchdog_ms");
  n = frame_of(&m, f);
  err |= write_file(dir, "fault.bin", f, n);
  memcpy(stream + s, garbage, 2);
  s += 2;
  memcpy(stream + s, f, n);
  s += n;

  memset(&m, 0, sizeof m);
  m.type = RIG_MSG_SAFE;
  m.u.safe.reason = RIG_FAULT_SAFE_REQUESTED;
  n = frame_of(&m, f);
  err |= write_file(dir, "safe.bin", f, n);

  memset(&m, 0, sizeof m);
  m.type = RIG_MSG_HELLO_REQUEST;
  n = frame_of(&m, f);
  err |= write_file(dir, "hello_request.bin", f, n);

  memset(&m, 0, sizeof m);
  m.type = RIG_MSG_START;
  m.u.start.sample_period_us = 1000;
  m.u.start.watchdog_ms = 50;
  n = frame_of(&m, f);
  err |= write_file(dir, "start.bin", f, n);
  memcpy(stream + s, f, n);
  s += n;

  err |= write_file(dir, "stream.bin", stream, s);
  if (err) fprintf(stderr, "make_corpus: could not write into %s\n", dir);
  return err;
}
