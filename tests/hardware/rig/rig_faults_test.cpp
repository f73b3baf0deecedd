// Faults on the rig path: garbage on the line, the emulator killed, a rig that stops answering,
// a server that stops answering (the rig's watchdog), a missed sample, the emulator's command
// line and clean exit.
#include "rig_test_util.h"

#include "maglev/control/loop.h"
#include "maglev/control/types.h"

#include <atomic>
#include <cmath>
#include <thread>

namespace maglev::rig::test {
namespace {

using namespace std::chrono_literals;

double ms_since(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

struct PdRun {
  config::Experiment ex;
  std::unique_ptr<RigPlant> plant;
  std::unique_ptr<control::Loop> loop;
};

PdRun pd_run(Connected& c, double duration_s, Clock::duration timeout) {
  PdRun r;
  r.ex = config::parse_experiment(cauca_pd_document(duration_s), sim::parse_options());
  RigPlantOptions po;
  po.missing_sample_timeout = timeout;
  r.plant = std::make_unique<RigPlant>(*c.link, c.hello, c.config, r.ex.sample_time_s, po);
  r.loop = std::make_unique<control::Loop>(*r.plant, *r.ex.controller, *r.ex.reference, r.ex.duration_s);
  return r;
}

TEST(RigFaults, GarbageOnTheLineIsSkippedCountedAndTheRunContinues) {
  ChildEmulator child({"--document", std::string(MAGLEV_SOURCE_DIR) + "/examples/cauca_pd_table4.json",
                       "--rig-id", "test-rig", "--garbage-every", "7", "--watchdog-ms", "2000"});
  Connected c = connect(child.pty());
  PdRun r = pd_run(c, 1.0, 2s);   // generous: a loaded machine stalls a pty now and then
  ASSERT_NO_THROW(r.loop->run());
  r.plant->safe();
  EXPECT_EQ(r.plant->samples_received(), 1001);
  const LinkCounters k = c.link->counters();
  // ~1000 samples / 7 bursts, each with a short bad frame: the decoder dropped them and
  // resynchronized at the burst's final 0x00 every time
  EXPECT_GT(k.crc_errors + k.framing_errors + k.version_errors + k.unknown_types, 100u);
  EXPECT_GT(k.bytes_discarded, 100u);
  EXPECT_GE(k.frames_ok, 1002u);   // HELLO and every sample
  EXPECT_NEAR(r.loop->trace().column("measured_gap_m")[999], 0.005, 3e-4);   // still levitating toward 5 mm
  child.kill(SIGTERM);
  const int status = child.wait();
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
  const std::string err = child.stderr_text();
  EXPECT_NE(err.find("samples sent"), std::string::npos) << err;
  EXPECT_NE(err.find("garbage bursts"), std::string::npos) << err;
}

// The disconnection itself is seen (EOF on the pty), long before the missing-sample timeout of
// 1 s: a bound with margin (on a quiet machine it is about a millisecond; a loaded one, with the
// sanitizers, takes tens), never an exact schedule.
TEST(RigFaults, EmulatorKilledMidRunIsARigFaultWellBeforeTheTimeout) {
  ChildEmulator child({"--document", std::string(MAGLEV_SOURCE_DIR) + "/examples/cauca_pd_table4.json",
                       "--rig-id", "test-rig", "--watchdog-ms", "2000"});
  Connected c = connect(child.pty());
  PdRun r = pd_run(c, 30.0, 1s);   // the timeout is far: the disconnection itself must be seen
  std::atomic<bool> killing{false};
  std::thread killer([&] {
    std::this_thread::sleep_for(500ms);
    killing = true;   // before the kill: the fault may be seen before kill() returns
    child.kill(SIGKILL);
  });
  try {
    r.loop->run();
    ADD_FAILURE() << "the run survived the emulator's death";
  } catch (const RigFault& f) {
    const double after_last = ms_since(r.plant->last_sample_arrival());
    EXPECT_TRUE(killing.load()) << f.what();
    EXPECT_EQ(f.kind(), RigFaultKind::disconnected) << f.what();
    EXPECT_NE(std::string(f.what()).find("disconnected"), std::string::npos) << f.what();
    EXPECT_LT(after_last, 400.0) << f.what();
    std::printf("RigFault %.2f ms after the last sample: %s\n", after_last, f.what());
  }
  killer.join();
  EXPECT_GT(r.plant->samples_received(), 100);
  EXPECT_FALSE(c.link->connected());
  EXPECT_THROW(r.plant->apply(0.1), RigFault);   // the fault sticks until the next start()
}

TEST(RigFaults, RigThatStopsAnsweringIsARigFaultByTimeout) {
  ChildEmulator child({"--document", std::string(MAGLEV_SOURCE_DIR) + "/examples/cauca_pd_table4.json",
                       "--rig-id", "test-rig", "--stop-answering-after-s", "1.0", "--watchdog-ms", "2000"});
  Connected c = connect(child.pty());
  PdRun r = pd_run(c, 30.0, 30ms);
  const auto t0 = Clock::now();
  try {
    r.loop->run();
    ADD_FAILURE() << "the run survived a silent rig";
  } catch (const RigFault& f) {
    const double after_last = ms_since(r.plant->last_sample_arrival());
    EXPECT_EQ(f.kind(), RigFaultKind::timeout) << f.what();
    EXPECT_NE(std::string(f.what()).find("no sample from rig test-rig within 30 ms (30 sample periods)"),
              std::string::npos)
        << f.what();
    EXPECT_GE(after_last, 30.0);
    EXPECT_LT(after_last, 100.0);
    EXPECT_GT(ms_since(t0), 900.0) << f.what();   // it ran until the rig went silent
  }
  EXPECT_TRUE(c.link->connected());   // the pty stayed open
}

TEST(RigFaults, DefaultTimeoutIsThreeSamplePeriodsAtLeast5ms) {
  Emulator emu(emulator_options());
  emu.start();
  Connected c = connect(emu.pty_path());
  RigPlant plant(*c.link, c.hello, c.config, 0.001);
  EXPECT_EQ(plant.missing_sample_timeout(), std::chrono::milliseconds(5));   // 1 ms rig: the floor
  RigHello slow = c.hello;
  slow.sample_period_us = 10000;
  RigPlant slow_plant(*c.link, slow, c.config, 0.01);
  EXPECT_EQ(slow_plant.missing_sample_timeout(), std::chrono::milliseconds(30));   // 3 periods
}

TEST(RigFaults, ServerThatStopsAnsweringTripsTheRigsWatchdog) {
  EmulatorOptions o = emulator_options();
  o.watchdog_ms = 50;
  Emulator emu(o);
  emu.start();
  Connected c = connect(emu.pty_path());
  RigPlantOptions po;
  po.missing_sample_timeout = 100ms;
  RigPlant plant(*c.link, c.hello, c.config, 0.001, po);
  plant.start();
  for (int k = 0; k < 20; ++k) plant.apply(0.4);
  const auto last_command = Clock::now();   // the last COMMAND went out before this
  EXPECT_GT(emu.output(), 0.39);
  // the server stops answering: samples keep coming, then FAULT(WATCHDOG)
  long samples_after = 0;
  double fault_ms = -1;
  const auto until = Clock::now() + 1s;
  while (fault_ms < 0 && Clock::now() < until) {
    const WaitResult w = c.link->wait_message_until(until);
    if (w.status != WaitStatus::message) continue;
    if (w.received.message.type == RIG_MSG_SAMPLE) ++samples_after;
    if (w.received.message.type == RIG_MSG_FAULT) {
      EXPECT_EQ(w.received.message.u.fault.code, RIG_FAULT_WATCHDOG);
      fault_ms = std::chrono::duration<double, std::milli>(w.received.arrival - last_command).count();
    }
  }
  std::printf("FAULT(WATCHDOG) %.2f ms after the last command (watchdog 50 ms), %ld samples in between\n", fault_ms,
              samples_after);
  ASSERT_GE(fault_ms, 0) << "no FAULT(WATCHDOG) within 1 s";
  EXPECT_GE(fault_ms, 49.0);          // not before the watchdog time
  EXPECT_LE(fault_ms, 50.0 + 15.0);   // and within a period and scheduling margin of it
  EXPECT_GE(samples_after, 40);
  EXPECT_EQ(emu.output(), 0.0);
  EXPECT_FALSE(emu.sampling());
  // no more samples after the fault
  const WaitResult w = c.link->wait_message(50ms);
  EXPECT_TRUE(w.status == WaitStatus::timeout || w.received.message.type == RIG_MSG_HEARTBEAT);
  // the driver, asked to go on, sees the fault
  try {
    plant.apply(0.4);
    ADD_FAILURE() << "apply() went on after the watchdog";
  } catch (const RigFault& f) {
    EXPECT_TRUE(f.kind() == RigFaultKind::timeout || f.kind() == RigFaultKind::sequence_gap ||
                f.kind() == RigFaultKind::rig_fault)
        << f.what();
  }
}

TEST(RigFaults, RigFaultMessageEndsTheRunWithItsCode) {
  Emulator emu(emulator_options());
  emu.start();
  Connected c = connect(emu.pty_path());
  RigPlantOptions po;
  po.missing_sample_timeout = 100ms;
  RigPlant plant(*c.link, c.hello, c.config, 0.001, po);
  plant.start();
  // a command outside the range sent behind the driver's back: the rig refuses it
  rig_message m{};
  m.type = RIG_MSG_COMMAND;
  m.u.command.seq = 0;
  m.u.command.value = 2.5f;
  c.link->send(m);
  try {
    for (int k = 0; k < 100; ++k) plant.apply(0.3);
    ADD_FAILURE() << "no fault";
  } catch (const RigFault& f) {
    EXPECT_EQ(f.kind(), RigFaultKind::rig_fault) << f.what();
    EXPECT_EQ(f.rig_code(), RIG_FAULT_COMMAND_RANGE);
    EXPECT_NE(std::string(f.what()).find("rig reported fault"), std::string::npos) << f.what();
  }
  EXPECT_EQ(emu.stats().commands_out_of_range, 1);
  EXPECT_EQ(emu.output(), 0.0);
}

TEST(RigFaults, MissedSampleIsASequenceGap) {
  EmulatorOptions o = emulator_options();
  o.drop_every = 50;
  Emulator emu(o);
  emu.start();
  Connected c = connect(emu.pty_path());
  RigPlantOptions po;
  po.missing_sample_timeout = 100ms;
  RigPlant plant(*c.link, c.hello, c.config, 0.001, po);
  plant.start();
  try {
    for (int k = 0; k < 200; ++k) plant.apply(0.3);
    ADD_FAILURE() << "no fault";
  } catch (const RigFault& f) {
    EXPECT_EQ(f.kind(), RigFaultKind::sequence_gap) << f.what();
    EXPECT_NE(std::string(f.what()).find("expected seq 49, got 50"), std::string::npos) << f.what();
  }
  EXPECT_EQ(plant.seq(), 48u);
  // the driver sent SAFE: the rig stopped
  std::this_thread::sleep_for(30ms);
  EXPECT_FALSE(emu.sampling());
}

TEST(RigFaults, DelayedSamplesStillAnsweredOneByOne) {
  EmulatorOptions o = emulator_options();
  o.delay_ms = 0.3;
  Emulator emu(o);
  emu.start();
  Connected c = connect(emu.pty_path());
  RigPlantOptions po;
  po.missing_sample_timeout = 100ms;
  RigPlant plant(*c.link, c.hello, c.config, 0.001, po);
  plant.start();
  for (int k = 0; k < 200; ++k) plant.apply(0.3);
  EXPECT_EQ(plant.samples_received(), 201);
  plant.safe();
}

TEST(RigFaults, EmulatorDisconnectAfterClosesThePty) {
  ChildEmulator child({"--preset", "cauca-lowcost", "--disconnect-after-s", "0.5"});
  SerialLink link(child.pty(), 115200);
  const auto t0 = Clock::now();
  WaitResult w;
  do {
    w = link.wait_message(2s);
  } while (w.status == WaitStatus::message);
  EXPECT_EQ(w.status, WaitStatus::disconnected);
  EXPECT_FALSE(link.connected());
  EXPECT_NE(link.disconnect_reason(), "");
  EXPECT_GT(ms_since(t0), 300.0);
  EXPECT_THROW(link.send(rig_message{RIG_MSG_HELLO_REQUEST, {}}), LinkError);
  const int status = child.wait();
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;
}

TEST(RigFaults, EmulatorCommandLine) {
  EXPECT_THROW(parse_emulator_arguments(2, std::vector<const char*>{"x", "--frobnicate"}.data()),
               std::invalid_argument);
  EXPECT_THROW(parse_emulator_arguments(1, std::vector<const char*>{"x"}.data()), std::invalid_argument);
  EXPECT_THROW(parse_emulator_arguments(3, std::vector<const char*>{"x", "--watchdog-ms", "0"}.data()),
               std::invalid_argument);
  EXPECT_THROW(parse_emulator_arguments(3, std::vector<const char*>{"x", "--document", "/no/such.json"}.data()),
               std::invalid_argument);
  const EmulatorOptions o = parse_emulator_arguments(
      9, std::vector<const char*>{"x", "--preset", "ecp-730", "--drop-every", "3", "--seed", "7", "--delay-ms", "1.5"}
             .data());
  EXPECT_EQ(o.preset, "ecp-730");
  EXPECT_EQ(o.drop_every, 3);
  EXPECT_EQ(o.seed.value_or(0), 7u);
  EXPECT_DOUBLE_EQ(o.delay_ms, 1.5);
  // a preset that contradicts the document
  EmulatorOptions bad = emulator_options();
  bad.preset = "ecp-730";
  EXPECT_THROW(Emulator{bad}, std::invalid_argument);
  // an unknown preset is the document parser's error
  EmulatorOptions unknown;
  unknown.preset = "maglev-9000";
  EXPECT_THROW(Emulator{unknown}, config::ConfigError);
  // ecp-730 and quanser-maglev: their models' ranges; quanser has a current sensor, ecp not
  for (const char* preset : {"ecp-730", "quanser-maglev"}) {
    EmulatorOptions p;
    p.preset = preset;
    Emulator emu(p);
    emu.start();
    Connected c = connect(emu.pty_path(), preset);
    EXPECT_EQ(c.hello.preset, preset);
    EXPECT_LT(c.hello.command_min, c.hello.command_max);
    RigPlantOptions po;
    po.missing_sample_timeout = 100ms;
    RigPlant plant(*c.link, c.hello, c.config, c.hello.sample_period_s(), po);
    const control::Measurement m = plant.start();
    EXPECT_TRUE(std::isfinite(m.gap_m));
    EXPECT_EQ(std::isfinite(m.current_A), std::string(preset) == "quanser-maglev") << preset;
    plant.safe();
  }
}

}  // namespace
}  // namespace maglev::rig::test
