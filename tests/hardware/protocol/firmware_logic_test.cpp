// The firmware's state machine (hardware/firmware/rig_logic.c) on the host: handshake, sampling,
// newest-valid-command rule, command watchdog, range checks, SAFE, heartbeat.
#include "rig_logic.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

namespace {

rig_logic_config config() {
  rig_logic_config c;
  std::memset(&c, 0, sizeof c);
  c.rig_id = "seed000-mega";
  c.preset = "cauca-lowcost";
  c.fw_major = 0;
  c.fw_minor = 1;
  c.fw_patch = 2;
  c.sample_period_us = 1000;
  c.period_min_us = 500;
  c.period_max_us = 20000;
  c.command_min = 0.0f;
  c.command_max = 1.0f;
  c.command_rate_max = 0.0f;
  c.watchdog_ms = 50;
  c.heartbeat_ms = 200;
  c.raw_gap_min = 5;
  c.raw_gap_max = 1018;
  c.cal_gain = -8.75e-6f;
  c.cal_offset = 0.008875f;
  return c;
}

rig_message msg(uint8_t type) {
  rig_message m;
  std::memset(&m, 0, sizeof m);
  m.type = type;
  return m;
}

rig_message start(uint32_t period_us = 0, uint16_t watchdog_ms = 0) {
  rig_message m = msg(RIG_MSG_START);
  m.u.start.sample_period_us = period_us;
  m.u.start.watchdog_ms = watchdog_ms;
  return m;
}

rig_message command(uint32_t seq, float value) {
  rig_message m = msg(RIG_MSG_COMMAND);
  m.u.command.seq = seq;
  m.u.command.value = value;
  return m;
}

struct Rig {
  rig_logic logic;
  rig_logic_out out;
  explicit Rig(const rig_logic_config& c = config()) {
    rig_logic_init(&logic, &c, 0);
    std::memset(&out, 0, sizeof out);
  }
  rig_logic_out& send(const rig_message& m, uint32_t now_us) {
    rig_logic_on_message(&logic, &m, now_us, &out);
    return out;
  }
  rig_logic_out& sample(uint16_t raw, uint32_t now_us) {
    rig_logic_on_sample(&logic, raw, now_us, &out);
    return out;
  }
  rig_logic_out& poll(uint32_t now_us) {
    rig_logic_poll(&logic, now_us, &out);
    return out;
  }
};

void expect_fault(const rig_logic_out& out, uint8_t code) {
  ASSERT_EQ(out.count, 1u);
  EXPECT_EQ(out.msg[0].type, RIG_MSG_FAULT);
  EXPECT_EQ(out.msg[0].u.fault.code, code) << rig_fault_name(out.msg[0].u.fault.code);
}

}  // namespace

TEST(FirmwareLogic, HelloDescribesTheRig) {
  Rig rig;
  rig_logic_out& out = rig.send(msg(RIG_MSG_HELLO_REQUEST), 10);
  ASSERT_EQ(out.count, 1u);
  const rig_hello& h = out.msg[0].u.hello;
  EXPECT_EQ(out.msg[0].type, RIG_MSG_HELLO);
  EXPECT_STREQ(h.rig_id, "seed000-mega");
  EXPECT_STREQ(h.preset, "cauca-lowcost");
  EXPECT_EQ(h.fw_minor, 1);
  EXPECT_EQ(h.fw_patch, 2);
  EXPECT_EQ(h.sample_period_us, 1000u);
  EXPECT_EQ(h.command_min, 0.0f);
  EXPECT_EQ(h.command_max, 1.0f);
  EXPECT_EQ(h.watchdog_ms, 50);
  EXPECT_EQ(h.cal_gain, -8.75e-6f);
  EXPECT_EQ(h.cal_offset, 0.008875f);
  // and it survives the codec
  uint8_t frame[RIG_MAX_FRAME];
  size_t n = rig_encode(&out.msg[0], frame, sizeof frame);
  ASSERT_GT(n, 0u);
  rig_decoder d;
  rig_decoder_init(&d);
  rig_message back;
  int got = 0;
  for (size_t i = 0; i < n; ++i) got += rig_decoder_feed(&d, frame[i], &back) == RIG_DECODE_MESSAGE;
  ASSERT_EQ(got, 1);
  EXPECT_STREQ(back.u.hello.preset, "cauca-lowcost");
}

TEST(FirmwareLogic, HeartbeatEvery200msWhileIdleOnly) {
  Rig rig;
  EXPECT_EQ(rig.poll(199999).count, 0u);
  rig_logic_out& out = rig.poll(200000);
  ASSERT_EQ(out.count, 1u);
  EXPECT_EQ(out.msg[0].type, RIG_MSG_HEARTBEAT);
  EXPECT_EQ(out.msg[0].u.heartbeat.seq, 0u);
  EXPECT_EQ(rig.poll(300000).count, 0u);
  ASSERT_EQ(rig.poll(400000).count, 1u);
  EXPECT_EQ(rig.out.msg[0].u.heartbeat.seq, 1u);
  // no heartbeat while sampling (the samples show the rig is alive)
  rig.send(start(), 400000);
  rig.sample(500, 401000);
  rig.send(command(0, 0.3f), 401500);
  EXPECT_EQ(rig.poll(401600).count, 0u);
  for (uint32_t t = 402000; t <= 1000000; t += 1000) {
    ASSERT_EQ(rig.sample(500, t).count, 1u);
    EXPECT_EQ(rig.out.msg[0].type, RIG_MSG_SAMPLE);
    rig.send(command(rig.logic.next_seq - 1, 0.3f), t + 300);
    ASSERT_EQ(rig.poll(t + 500).count, 0u) << t;
  }
}

TEST(FirmwareLogic, StartSamplesFromSeqZeroWithOutputZeroUntilACommand) {
  Rig rig;
  EXPECT_EQ(rig.sample(500, 1000).count, 0u);  // idle: no samples
  EXPECT_EQ(rig.send(start(), 5000).count, 0u);
  EXPECT_TRUE(rig.logic.running);
  EXPECT_EQ(rig.logic.period_us, 1000u);
  EXPECT_EQ(rig.logic.watchdog_ms, 50);
  for (uint32_t k = 0; k < 3; ++k) {
    rig_logic_out& out = rig.sample(static_cast<uint16_t>(100 + k), 6000 + 1000 * k);
    ASSERT_EQ(out.count, 1u);
    const rig_sample& s = out.msg[0].u.sample;
    EXPECT_EQ(s.seq, k);
    EXPECT_EQ(s.rig_time_us, 6000 + 1000 * k);
    EXPECT_EQ(s.raw_gap, 100 + k);
    EXPECT_EQ(s.raw_current, 0xFFFF);
    EXPECT_TRUE(std::isnan(s.current_a));
    EXPECT_FLOAT_EQ(s.gap_m, -8.75e-6f * static_cast<float>(100 + k) + 0.008875f);
    EXPECT_EQ(s.flags, RIG_SAMPLE_OUTPUT_ZERO);
    EXPECT_EQ(rig.logic.output, 0.0f);
  }
  rig.send(command(2, 0.42f), 8500);
  EXPECT_EQ(rig.logic.output, 0.42f);
  ASSERT_EQ(rig.sample(100, 9000).count, 1u);
  EXPECT_EQ(rig.out.msg[0].u.sample.flags, 0);
  EXPECT_EQ(rig.out.msg[0].u.sample.seq, 3u);
}

TEST(FirmwareLogic, AppliesTheNewestValidCommandAndHoldsIt) {
  Rig rig;
  rig.send(start(), 0);
  for (uint32_t k = 0; k < 6; ++k) rig.sample(500, 1000 * (k + 1));  // samples 0..5 sent
  rig.send(command(4, 0.4f), 6100);
  EXPECT_EQ(rig.logic.output, 0.4f);
  rig.send(command(3, 0.3f), 6200);  // older than the applied one: ignored
  EXPECT_EQ(rig.logic.output, 0.4f);
  rig.send(command(4, 0.9f), 6250);  // the same seq again: ignored
  EXPECT_EQ(rig.logic.output, 0.4f);
  rig.send(command(6, 0.6f), 6300);  // answers a sample not sent yet: ignored
  EXPECT_EQ(rig.logic.output, 0.4f);
  rig.send(command(5, 0.5f), 6400);
  EXPECT_EQ(rig.logic.output, 0.5f);
  // held over samples without an answer (within the watchdog)
  for (uint32_t k = 0; k < 40; ++k) {
    rig.sample(500, 7000 + 1000 * k);
    EXPECT_EQ(rig.poll(7000 + 1000 * k + 1).count, 0u);
    EXPECT_EQ(rig.logic.output, 0.5f);
  }
}

TEST(FirmwareLogic, WatchdogZeroesTheOutputAndStopsSampling) {
  Rig rig;
  rig.send(start(), 0);
  rig.sample(500, 1000);
  rig.send(command(0, 0.7f), 10000);  // the last valid command, at 10 ms
  EXPECT_EQ(rig.logic.output, 0.7f);
  for (uint32_t t = 11000; t < 60000; t += 1000) {
    rig.sample(500, t);
    ASSERT_EQ(rig.poll(t + 999).count, 0u) << t;
  }
  EXPECT_EQ(rig.poll(59999).count, 0u);
  expect_fault(rig.poll(60000), RIG_FAULT_WATCHDOG);  // 50 ms after the last valid command
  EXPECT_FALSE(rig.logic.running);
  EXPECT_EQ(rig.logic.output, 0.0f);
  EXPECT_EQ(rig.sample(500, 61000).count, 0u);  // no more samples
  rig.send(command(1, 0.7f), 61500);            // a late command does not revive the output
  EXPECT_EQ(rig.logic.output, 0.0f);
  EXPECT_EQ(rig.poll(62000).count, 0u);  // idle: heartbeats resume 200 ms later
  ASSERT_EQ(rig.poll(260000).count, 1u);
  EXPECT_EQ(rig.out.msg[0].type, RIG_MSG_HEARTBEAT);
  // the next START begins again at seq 0
  rig.send(start(), 300000);
  ASSERT_EQ(rig.sample(500, 301000).count, 1u);
  EXPECT_EQ(rig.out.msg[0].u.sample.seq, 0u);
  EXPECT_EQ(rig.out.msg[0].u.sample.flags, RIG_SAMPLE_OUTPUT_ZERO);
}

TEST(FirmwareLogic, WatchdogWithoutAnyCommandAndConfiguredByStart) {
  Rig rig;
  rig.send(start(2000, 20), 100);
  EXPECT_EQ(rig.logic.period_us, 2000u);
  EXPECT_EQ(rig.logic.watchdog_ms, 20);
  EXPECT_EQ(rig.poll(20099).count, 0u);
  expect_fault(rig.poll(20100), RIG_FAULT_WATCHDOG);  // armed by START itself
  // START with 0: the rig's own values again
  rig.send(start(0, 0), 30000);
  EXPECT_EQ(rig.logic.period_us, 1000u);
  EXPECT_EQ(rig.logic.watchdog_ms, 50);
  EXPECT_EQ(rig.poll(79999).count, 0u);
  expect_fault(rig.poll(80000), RIG_FAULT_WATCHDOG);
}

TEST(FirmwareLogic, WatchdogAcrossTheClockWrap) {
  Rig rig;
  uint32_t t0 = 0xFFFFFFFFu - 20000u;
  rig.send(start(), t0);
  rig.sample(500, t0 + 1000);
  rig.send(command(0, 0.2f), t0 + 1500);
  EXPECT_EQ(rig.poll(t0 + 1500 + 49999).count, 0u);  // past the wrap
  expect_fault(rig.poll(t0 + 1500 + 50000), RIG_FAULT_WATCHDOG);
}

TEST(FirmwareLogic, CommandOutsideTheRangeIsNotApplied) {
  const float bad[] = {1.0001f, -0.0001f, 2.0f, std::numeric_limits<float>::quiet_NaN(),
                       std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity()};
  for (float v : bad) {
    SCOPED_TRACE(v);
    Rig rig;
    rig.send(start(), 0);
    rig.sample(500, 1000);
    rig.sample(500, 2000);
    rig.send(command(0, 0.5f), 1500);
    EXPECT_EQ(rig.logic.output, 0.5f);
    expect_fault(rig.send(command(1, v), 2500), RIG_FAULT_COMMAND_RANGE);
    EXPECT_EQ(rig.logic.output, 0.0f);
    EXPECT_FALSE(rig.logic.running);
    EXPECT_EQ(rig.sample(500, 3000).count, 0u);
  }
  // the bounds themselves are in range
  Rig rig;
  rig.send(start(), 0);
  rig.sample(500, 1000);
  rig.sample(500, 2000);
  EXPECT_EQ(rig.send(command(0, 1.0f), 2100).count, 0u);
  EXPECT_EQ(rig.logic.output, 1.0f);
  EXPECT_EQ(rig.send(command(1, 0.0f), 2200).count, 0u);
  EXPECT_EQ(rig.logic.output, 0.0f);
  EXPECT_TRUE(rig.logic.running);
}

TEST(FirmwareLogic, SafeZeroesStopsAndAcknowledges) {
  Rig rig;
  rig.send(start(), 0);
  rig.sample(500, 1000);
  rig.send(command(0, 0.8f), 1200);
  rig_message safe = msg(RIG_MSG_SAFE);
  safe.u.safe.reason = RIG_FAULT_SAFE_REQUESTED;
  rig_logic_out& out = rig.send(safe, 1500);
  expect_fault(out, RIG_FAULT_SAFE_REQUESTED);
  EXPECT_STREQ(out.msg[0].u.fault.detail, "SAFE_REQUESTED");
  EXPECT_EQ(rig.logic.output, 0.0f);
  EXPECT_FALSE(rig.logic.running);
  EXPECT_EQ(rig.sample(500, 2000).count, 0u);
  // when idle too, with the server's reason echoed
  safe.u.safe.reason = RIG_FAULT_WATCHDOG;
  expect_fault(rig.send(safe, 3000), RIG_FAULT_SAFE_REQUESTED);
  EXPECT_STREQ(rig.out.msg[0].u.fault.detail, "WATCHDOG");
}

TEST(FirmwareLogic, SensorOutOfRangeFaults) {
  Rig rig;
  rig.send(start(), 0);
  EXPECT_EQ(rig.sample(5, 1000).count, 1u);
  EXPECT_EQ(rig.sample(1018, 2000).count, 1u);
  expect_fault(rig.sample(1019, 3000), RIG_FAULT_SENSOR_RANGE);
  EXPECT_FALSE(rig.logic.running);
  rig.send(start(), 4000);
  expect_fault(rig.sample(4, 5000), RIG_FAULT_SENSOR_RANGE);
}

TEST(FirmwareLogic, UnsupportedPeriodIsRefused) {
  Rig rig;
  expect_fault(rig.send(start(100), 0), RIG_FAULT_INTERNAL);
  EXPECT_FALSE(rig.logic.running);
  expect_fault(rig.send(start(20001), 0), RIG_FAULT_INTERNAL);
  EXPECT_FALSE(rig.logic.running);
  EXPECT_EQ(rig.send(start(20000), 0).count, 0u);
  EXPECT_TRUE(rig.logic.running);
}

TEST(FirmwareLogic, OwnFaultGoesSafe) {
  Rig rig;
  rig.send(start(), 0);
  rig.sample(500, 1000);
  rig.send(command(0, 0.5f), 1100);
  rig_logic_fault(&rig.logic, RIG_FAULT_OVERRUN, "sample period missed", 2500, &rig.out);
  expect_fault(rig.out, RIG_FAULT_OVERRUN);
  EXPECT_STREQ(rig.out.msg[0].u.fault.detail, "sample period missed");
  EXPECT_EQ(rig.logic.output, 0.0f);
  EXPECT_FALSE(rig.logic.running);
}

TEST(FirmwareLogic, RateLimitClampsAndFlags) {
  rig_logic_config c = config();
  c.command_rate_max = 100.0f;  // per second: 0.1 per 1 ms sample
  Rig rig(c);
  rig.send(start(), 0);
  rig.sample(500, 1000);
  rig.send(command(0, 0.35f), 1200);
  EXPECT_EQ(rig.logic.output, 0.0f);  // moves at the samples
  const float expected[] = {0.1f, 0.2f, 0.3f, 0.35f, 0.35f};
  for (int k = 0; k < 5; ++k) {
    rig.sample(500, static_cast<uint32_t>(2000 + 1000 * k));
    rig.send(command(static_cast<uint32_t>(k + 1), 0.35f), static_cast<uint32_t>(2200 + 1000 * k));
    EXPECT_NEAR(rig.logic.output, expected[k], 1e-6f) << k;
    EXPECT_EQ(rig.out.count, 0u);
  }
  // flags: clamped while held back
  Rig r2(c);
  r2.send(start(), 0);
  r2.sample(500, 1000);
  r2.send(command(0, 1.0f), 1200);
  ASSERT_EQ(r2.sample(500, 2000).count, 1u);
  EXPECT_EQ(r2.out.msg[0].u.sample.flags, RIG_SAMPLE_COMMAND_CLAMPED);
}

// The whole loop through the codec: a "server" answers every SAMPLE with COMMAND(seq k), 500
// samples long, and the rig never faults; then the server goes quiet and the watchdog trips.
TEST(FirmwareLogic, LoopThroughTheCodec) {
  Rig rig;
  rig_decoder to_rig, to_server;
  rig_decoder_init(&to_rig);
  rig_decoder_init(&to_server);
  uint8_t frame[RIG_MAX_FRAME];
  auto wire = [&](const rig_message& m, rig_decoder& d, std::vector<rig_message>& got) {
    size_t n = rig_encode(&m, frame, sizeof frame);
    ASSERT_GT(n, 0u);
    for (size_t i = 0; i < n; ++i) {
      rig_message out;
      if (rig_decoder_feed(&d, frame[i], &out) == RIG_DECODE_MESSAGE) got.push_back(out);
    }
  };
  std::vector<rig_message> at_rig, at_server;
  wire(start(), to_rig, at_rig);
  ASSERT_EQ(at_rig.size(), 1u);
  rig.send(at_rig[0], 0);
  uint32_t t = 0;
  for (uint32_t k = 0; k < 500; ++k) {
    t += 1000;
    rig.sample(static_cast<uint16_t>(400 + k % 100), t);
    ASSERT_EQ(rig.out.count, 1u);
    at_server.clear();
    wire(rig.out.msg[0], to_server, at_server);
    ASSERT_EQ(at_server.size(), 1u);
    ASSERT_EQ(at_server[0].u.sample.seq, k);
    at_rig.clear();
    wire(command(k, 0.25f + 0.001f * static_cast<float>(k % 100)), to_rig, at_rig);
    ASSERT_EQ(at_rig.size(), 1u);
    rig.send(at_rig[0], t + 400);
    ASSERT_EQ(rig.out.count, 0u);
    ASSERT_EQ(rig.poll(t + 500).count, 0u);
    EXPECT_EQ(rig.logic.output, at_rig[0].u.command.value);
  }
  for (int i = 0; i < 49; ++i) {
    t += 1000;
    rig.sample(500, t);
    ASSERT_EQ(rig.poll(t).count, 0u) << i;
  }
  expect_fault(rig.poll(t + 1400), RIG_FAULT_WATCHDOG);
  EXPECT_EQ(to_rig.stats.frames_ok, 501u);
  EXPECT_EQ(to_server.stats.frames_ok, 500u);
}
