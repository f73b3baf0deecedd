// The whole rig path over the emulator on a pseudo-terminal: handshake, a PD run through
// control::Loop with RigPlant compared with the twin's batch run, saturation, SAFE, heartbeats.
#include "rig_test_util.h"

#include "maglev/control/loop.h"
#include "maglev/control/types.h"
#include "maglev/sim/batch.h"

#include <cmath>
#include <thread>

#include <pthread.h>
#include <sched.h>

namespace maglev::rig::test {
namespace {

using namespace std::chrono_literals;

TEST(RigPath, HandshakeGivesTheRigsHello) {
  EmulatorOptions o = emulator_options();
  o.watchdog_ms = 40;
  Emulator emu(o);
  emu.start();
  SerialLink link(emu.pty_path(), 115200);
  const RigHello h = handshake(link, 5s);
  EXPECT_EQ(h.rig_id, "test-rig");
  EXPECT_EQ(h.preset, "cauca-lowcost");
  EXPECT_EQ(h.sample_period_us, 1000u);
  EXPECT_DOUBLE_EQ(h.command_min, 0.0);   // cauca-lowcost: normalized duty in [0, 1]
  EXPECT_DOUBLE_EQ(h.command_max, 1.0);
  EXPECT_EQ(h.watchdog_ms, 40);
  EXPECT_GT(h.cal_gain, 0.0);
  EXPECT_EQ(h.fw_major, 1);
  // a second handshake on the same link works too (the rig answers every request)
  EXPECT_EQ(handshake(link, 5s).rig_id, "test-rig");
  EXPECT_GE(emu.stats().hellos_sent, 2);
}

TEST(RigPath, RefusesASampleTimeOtherThanTheRigsAndAnotherPreset) {
  Emulator emu(emulator_options());
  emu.start();
  Connected c = connect(emu.pty_path());
  try {
    RigPlant plant(*c.link, c.hello, c.config, 0.002);
    ADD_FAILURE() << "accepted 2 ms on a 1 ms rig";
  } catch (const control::ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("differs from rig test-rig's sample period"), std::string::npos) << e.what();
  }
  RigConfig other = c.config;
  other.preset = "ecp-730";
  EXPECT_THROW(RigPlant(*c.link, c.hello, other, 0.001), control::ParameterError);
  EXPECT_NO_THROW(RigPlant(*c.link, c.hello, c.config, 0.001));
}

TEST(RigPath, HeartbeatsWhileIdle) {
  Emulator emu(emulator_options());
  emu.start();
  SerialLink link(emu.pty_path(), 115200);
  int heartbeats = 0;
  const auto until = Clock::now() + 700ms;
  while (Clock::now() < until) {
    const WaitResult w = link.wait_message_until(until);
    if (w.status == WaitStatus::message && w.received.message.type == RIG_MSG_HEARTBEAT) ++heartbeats;
  }
  // every 200 ms: 3 in 700 ms (2 at least, allowing for a slow start)
  EXPECT_GE(heartbeats, 2);
  EXPECT_LE(heartbeats, 4);
}

// The cauca-lowcost PD of Table 4 for 3 s on the emulator, through the same Loop and controller
// as the twin's batch run of the same document. Returns the largest differences from the twin.
struct TwinComparison {
  double max_gap_m = 0, max_command = 0;
  EmulatorStats emulator;
};

TwinComparison pd_run_against_twin(double lockstep_ms) {
  TwinComparison out;
  const double duration_s = 3.0;
  const nlohmann::json doc = cauca_pd_document(duration_s);
  EmulatorOptions o = emulator_options(duration_s);
  o.wait_for_command_ms = lockstep_ms;
  // A loaded machine can hold a pty's data back for tens of ms now and then (measured up to
  // ~100 ms here with load 9 on 2 cores); these runs judge the data path and the every-sample
  // exchange, so the watchdog and the missing-sample timeout are generous. Their timing is
  // judged by the fault tests.
  o.watchdog_ms = 2000;
  Emulator emu(o);
  emu.start();
  Connected c = connect(emu.pty_path());

  config::Experiment ex = config::parse_experiment(doc, sim::parse_options());
  RigPlantOptions po;
  po.missing_sample_timeout = 2s;   // judged below: not a single sample may be missed
  RigPlant plant(*c.link, c.hello, c.config, ex.sample_time_s, po);
  control::Loop loop(plant, *ex.controller, *ex.reference, ex.duration_s);
  const bool rt = set_realtime_priority(10);   // as a session thread driving a rig does
  EXPECT_NO_THROW(loop.run());
  if (rt) {
    sched_param normal{};
    pthread_setschedparam(pthread_self(), SCHED_OTHER, &normal);
  }
  plant.safe();

  const long n = loop.samples_total();
  EXPECT_EQ(n, 3000);
  EXPECT_EQ(loop.samples_done(), n);
  EXPECT_EQ(plant.samples_received(), n + 1);   // SAMPLE 0 … 3000, none missed
  EXPECT_EQ(plant.commands_sent(), n);          // every one answered
  EXPECT_EQ(plant.ignored_messages(), 0);
  EXPECT_EQ(plant.saturations(), 0);            // the PD clamps to [0, 1] itself

  std::this_thread::sleep_for(20ms);
  out.emulator = emu.stats();
  EXPECT_EQ(out.emulator.commands_received, n);   // the rig applied every command
  EXPECT_EQ(out.emulator.samples_dropped, 0);
  EXPECT_EQ(out.emulator.faults_sent, 1);         // the SAFE acknowledgement, nothing else
  std::printf("%s\n", emu.status_line().c_str());

  const sim::BatchRun twin = sim::run_batch(doc);
  const auto& a = loop.trace();
  const auto& b = twin.loop->trace();
  EXPECT_EQ(a.rows(), b.rows());
  if (a.rows() != b.rows() || a.rows() == 0) return out;
  const auto ga = a.column("measured_gap_m"), gb = b.column("measured_gap_m");
  const auto ca = a.column("command"), cb = b.column("command");
  size_t worst = 0;
  for (size_t k = 0; k < a.rows(); ++k) {
    if (std::abs(ga[k] - gb[k]) > out.max_gap_m) {
      out.max_gap_m = std::abs(ga[k] - gb[k]);
      worst = k;
    }
    out.max_command = std::max(out.max_command, std::abs(ca[k] - cb[k]));
  }
  std::printf("emulated vs twin over %zu samples: max |gap| diff %.3g m (at sample %zu), max |command| diff %.3g\n",
              a.rows(), out.max_gap_m, worst, out.max_command);
  // the run itself did what the twin does: it lifted the ball to 5 mm
  EXPECT_NEAR(ga[a.rows() - 1], 0.005, 1e-4);
  EXPECT_NEAR(gb[b.rows() - 1], 0.005, 1e-4);
  const LatencySummary lat = plant.latency_summary();
  EXPECT_EQ(lat.count, static_cast<size_t>(n));
  std::printf("sample-in -> command-out latency: p50 %.1f us, p99 %.1f us, max %.1f us\n", lat.p50_s * 1e6,
              lat.p99_s * 1e6, lat.max_s * 1e6);
  EXPECT_GT(lat.p50_s, 0.0);
  EXPECT_LT(lat.p50_s, 1e-3);   // well within a period
  return out;
}

// The run is the twin's, sample for sample, when every command arrives before the next tick.
// Lockstep makes sure of that on a loaded machine (a tick waits up to 20 ms for its command;
// none may be stale). What is left is the float32 of the wire: the gap to 2^-24 relative
// (≈ 0.5 nm at 8 mm) and the command to 2^-24 of full scale, amplified by the PD's derivative.
// Measured: ~1e-10 m on the gap, ~1e-7 on the command (a [0, 1] duty).
TEST(RigPath, PdRunOnTheEmulatorEqualsTheTwinsBatchRun) {
  const TwinComparison r = pd_run_against_twin(20.0);
  EXPECT_EQ(r.emulator.stale_ticks, 0);
  EXPECT_LT(r.max_gap_m, 1e-8);    // 10 nm on a 3 mm move
  EXPECT_LT(r.max_command, 1e-5);
}

// The same in plain real time: every sample answered, none missed, the ball lifted to 5 mm
// (checked in pd_run_against_twin). At a tick whose command had not arrived yet (a stale tick)
// the rig holds the previous command, as the firmware does: on an idle machine there are none
// and the run must meet the lockstep bound; a loaded one delays a pty's data by a few ms now
// and then (measured: up to ~18 ms with load 9 on 2 cores), and a burst of held commands is a
// different run of an unstable plant (seen: a 4 mm transient that the PD recovered from), so
// with stale ticks only the run's completion and its end are judged.
TEST(RigPath, PdRunInRealTimeFollowsTheTwin) {
  const TwinComparison r = pd_run_against_twin(0.0);
  const long stale = r.emulator.stale_ticks;
  if (stale == 0) {
    EXPECT_LT(r.max_gap_m, 1e-8);
    EXPECT_LT(r.max_command, 1e-5);
  } else {
    std::printf("%ld stale ticks: the twin bound is not judged (max |gap| diff %.3g m)\n", stale, r.max_gap_m);
  }
}

TEST(RigPath, CommandsOutOfRangeAreSaturatedAndCountedBeforeSending) {
  Emulator emu(emulator_options());
  emu.start();
  Connected c = connect(emu.pty_path());
  RigPlantOptions po;
  po.missing_sample_timeout = 100ms;
  RigPlant plant(*c.link, c.hello, c.config, 0.001, po);
  plant.start();
  plant.apply(0.3);
  EXPECT_EQ(plant.saturations(), 0);
  EXPECT_DOUBLE_EQ(plant.last_command(), static_cast<double>(0.3f));
  plant.apply(1.7);
  EXPECT_EQ(plant.saturations(), 1);
  EXPECT_DOUBLE_EQ(plant.last_command(), 1.0);
  plant.apply(-0.25);
  EXPECT_EQ(plant.saturations(), 2);
  EXPECT_DOUBLE_EQ(plant.last_command(), 0.0);
  plant.apply(control::kNaN);   // holds the last value
  EXPECT_EQ(plant.saturations(), 3);
  EXPECT_DOUBLE_EQ(plant.last_command(), 0.0);
  plant.apply(0.5);
  EXPECT_EQ(plant.saturations(), 3);
  plant.safe();
  std::this_thread::sleep_for(20ms);
  // the rig never saw a command out of its range: no COMMAND_RANGE fault, all 5 applied
  const EmulatorStats st = emu.stats();
  EXPECT_EQ(st.commands_out_of_range, 0);
  EXPECT_EQ(st.commands_received, 5);
  const auto f = emu.faults();
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0], RIG_FAULT_SAFE_REQUESTED);
}

TEST(RigPath, RateLimitDeclaredByTheRigIsAppliedBeforeSending) {
  EmulatorOptions o = emulator_options();
  o.command_rate_max = 100.0;   // per second: 0.1 per 1 ms sample
  Emulator emu(o);
  emu.start();
  Connected c = connect(emu.pty_path());
  EXPECT_DOUBLE_EQ(c.hello.command_rate_max, 100.0);
  RigPlantOptions po;
  po.missing_sample_timeout = 100ms;
  RigPlant plant(*c.link, c.hello, c.config, 0.001, po);
  plant.start();
  plant.apply(0.0);
  plant.apply(1.0);
  EXPECT_NEAR(plant.last_command(), 0.1, 1e-6);
  EXPECT_EQ(plant.saturations(), 1);
  plant.apply(0.15);
  EXPECT_NEAR(plant.last_command(), 0.15, 1e-6);
  EXPECT_EQ(plant.saturations(), 1);
  plant.safe();
  std::this_thread::sleep_for(20ms);
  EXPECT_EQ(emu.stats().commands_rate_clamped, 0);   // nothing for the rig to clamp
}

TEST(RigPath, SafeStopsTheRigWhichAcknowledges) {
  Emulator emu(emulator_options());
  emu.start();
  Connected c = connect(emu.pty_path());
  RigPlantOptions po;
  po.missing_sample_timeout = 100ms;
  RigPlant plant(*c.link, c.hello, c.config, 0.001, po);
  plant.start();
  for (int k = 0; k < 10; ++k) plant.apply(0.4);
  EXPECT_TRUE(plant.safe());
  EXPECT_FALSE(plant.running());
  EXPECT_THROW(plant.apply(0.4), RigFault);
  bool acknowledged = false;
  const auto until = Clock::now() + 500ms;
  while (!acknowledged && Clock::now() < until) {
    const WaitResult w = c.link->wait_message_until(until);
    if (w.status == WaitStatus::message && w.received.message.type == RIG_MSG_FAULT)
      acknowledged = w.received.message.u.fault.code == RIG_FAULT_SAFE_REQUESTED;
  }
  EXPECT_TRUE(acknowledged);
  EXPECT_FALSE(emu.sampling());
  EXPECT_EQ(emu.output(), 0.0);
  // and a new run starts from seq 0
  const control::Measurement m = plant.start();
  EXPECT_NEAR(m.gap_m, 0.008, 1e-6);   // the document's initial state: on the floor
  EXPECT_EQ(plant.seq(), 0u);
  plant.apply(0.4);
  EXPECT_EQ(plant.seq(), 1u);
  plant.safe();
}

}  // namespace
}  // namespace maglev::rig::test
