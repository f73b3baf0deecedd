// maglev-rig-emulator as a library: a rig on a pseudo-terminal that behaves like the firmware
// and runs the simulated twin (sim::SimulatedRig, built from an experiment document's plant part
// exactly as sim::run_batch builds it) in real time.
//
//   - HELLO_REQUEST → HELLO (rig id, preset, version, sample period = the document's
//     sample_time_s, the command range = the preset model's [input_min, input_max], the command
//     rate limit, watchdog_ms, calibration).
//   - HEARTBEAT every 200 ms while not sampling.
//   - START (period 0 or the rig's own; another → FAULT(INTERNAL); its watchdog_ms, 0: the
//     rig's own): plant.start() and SAMPLE 0 one period later; then at each tick k
//     (clock_nanosleep, TIMER_ABSTIME, CLOCK_MONOTONIC, period = the sample period) the plant advances one sample
//     with the command it holds — the newest valid COMMAND, i.e. the one answering sample k−1
//     when it arrived in time, else the previous — and SAMPLE k is sent. So when every command
//     arrives before the next tick the run equals sim::run_batch of the same document sample for
//     sample (up to the float32 of the wire).
//   - the watchdog: no valid command for watchdog_ms → output zero, FAULT(WATCHDOG), stop
//     sampling until the next START. SAFE → output zero, stop, FAULT(SAFE_REQUESTED). A command
//     outside the declared range is not applied: output zero, FAULT(COMMAND_RANGE), stop. With
//     a declared rate limit the output moves toward the newest command by at most
//     rate · period per sample (sample flag COMMAND_CLAMPED while it is held back).
//     docs/rig-protocol.md is the protocol; this is its session state machine.
//   - a tick woken more than half a period late counts as late; one more than a period late
//     re-anchors the schedule (the next tick a period after it) instead of sending a burst.
//
// Fault injection for tests: drop every Nth sample (its seq is used up), delay each sample's
// send, garbage bytes (with 0x00) before every Nth frame, stop answering (the pty stays open),
// close the pty (disconnect).
#pragma once

#include "rig_protocol.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace maglev::rig {

struct EmulatorOptions {
  std::string preset;                       // required unless the document gives it (must agree)
  std::optional<nlohmann::json> document;   // an experiment document; its plant and sample_time_s
  std::string rig_id = "emulator";          // at most 16 bytes
  int watchdog_ms = 50;                     // 1 … 65535
  std::optional<std::uint64_t> seed;        // overrides the document's plant.seed
  unsigned baud = 115200;                   // set on the pty (a pty ignores it)
  std::optional<double> cal_gain, cal_offset;   // default: the travel over 60000 counts, offset 0
  double command_rate_max = 0.0;            // declared in HELLO and enforced; 0: none
  // A narrower actuator than the preset's (a rig with a weaker amplifier): the command range
  // declared in HELLO and enforced. Default: the preset model's [input_min, input_max].
  std::optional<double> command_min, command_max;
  // fault injection
  long drop_every = 0;                      // skip sending every Nth sample (seq still advances)
  double delay_ms = 0.0;                    // delay each sample's send by this much
  long garbage_every = 0;                   // ~8 random bytes incl. 0x00 before every Nth frame
  double stop_answering_after_s = -1.0;     // then send nothing, ignore input, keep the pty open
  double disconnect_after_s = -1.0;         // then close the pty (finished() becomes true)
  bool realtime_priority = true;            // try SCHED_FIFO for its threads (ignored if refused)
  // Lockstep, for equivalence tests on a loaded machine: at tick k a rig that has not yet got
  // the command answering sample k−1 waits up to this long for it (a real rig does not wait:
  // it holds the previous command, a "stale tick"). 0: off.
  double wait_for_command_ms = 0.0;
};

// Parses the command line (argv[0] skipped); reads --document FILE. Throws std::invalid_argument
// with a message that includes the usage.
EmulatorOptions parse_emulator_arguments(int argc, const char* const* argv);
std::string emulator_usage();

struct EmulatorStats {
  long starts = 0;
  long ticks = 0;               // plant samples taken (SAMPLE 0 included)
  long samples_sent = 0;
  long samples_dropped = 0;     // by --drop-every
  long commands_received = 0;   // valid commands applied
  long commands_ignored = 0;    // stale, duplicate, future seq, or while not sampling
  long commands_out_of_range = 0;
  long commands_rate_clamped = 0;
  long late_ticks = 0;          // woken more than half a period after the deadline
  long reanchors = 0;           // more than a period late: schedule moved
  long stale_ticks = 0;         // tick k > 0 without the command answering k−1 (an older one held)
  long faults_sent = 0;
  long heartbeats_sent = 0;
  long hellos_sent = 0;
  long garbage_bursts = 0;
  long frames_unsent = 0;       // a write that would block (nobody reading the pty): dropped
  long watchdog_faults = 0;
  double max_tick_lateness_s = 0.0;
  double max_step_s = 0.0;      // the longest plant step (SUNDIALS) of a tick
  long slow_steps = 0;          // plant steps longer than half a period
  long lockstep_waits = 0;      // ticks that waited for their command (wait_for_command_ms)
};

class Emulator {
 public:
  // Parses the document (config::ConfigError for a bad one), builds the simulated rig, opens
  // the pseudo-terminal (std::runtime_error naming the call that failed). Threads start with
  // start().
  explicit Emulator(EmulatorOptions options);
  ~Emulator();   // stop()
  Emulator(const Emulator&) = delete;
  Emulator& operator=(const Emulator&) = delete;

  // The slave side's path, e.g. "/dev/pts/5": what a SerialLink opens.
  const std::string& pty_path() const;
  const rig_hello& hello() const;

  void start();
  // Stops the threads and closes the pty. Idempotent.
  void stop();
  // True once the emulator closed its pty by itself (--disconnect-after-s).
  bool finished() const;

  EmulatorStats stats() const;
  bool sampling() const;
  // The output the plant gets now: 0 after the watchdog, SAFE or a range fault.
  double output() const;
  // The codes of the FAULTs sent so far, in order.
  std::vector<std::uint8_t> faults() const;
  // One line: "maglev-rig-emulator: 3001 samples sent, 3000 commands received, faults: none, ..."
  std::string status_line() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace maglev::rig
