// The rig driver: a physical rig (or maglev-rig-emulator) as a control::Plant, paced by the
// rig's own samples. The same control::Loop that runs the simulated twin runs it: start()
// sends START and returns SAMPLE 0; each apply(command) sends the COMMAND answering the
// current sample and blocks until the rig's next SAMPLE, whose measurement it returns.
//
// Anything that breaks the one-command-per-sample exchange ends the run: no SAMPLE within the
// missing-sample timeout, the link disconnected, a FAULT from the rig, a sequence gap (a sample
// the rig sent that never arrived), a HELLO in mid-run (the rig restarted). The driver then sends
// SAFE (best effort) and throws RigFault, and keeps throwing it until the next start().
//
//   SerialLink link(cfg.device, cfg.baud);
//   RigHello hello = handshake(link);                          // HELLO_REQUEST → HELLO
//   RigPlant plant(link, hello, cfg, experiment.sample_time_s); // refuses a sample time ≠ the rig's
//   control::Loop loop(plant, *experiment.controller, *experiment.reference, experiment.duration_s);
//   try { loop.run(); plant.safe(); } catch (const RigFault& f) { ... f.kind(), f.what() ... }
#pragma once

#include "maglev/control/plant.h"
#include "maglev/rig/rig_config.h"
#include "maglev/rig/serial_link.h"

#include <chrono>
#include <cstdint>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace maglev::rig {

// What the rig said about itself in HELLO, in double precision.
struct RigHello {
  std::string rig_id;
  std::string preset;
  int fw_major = 0, fw_minor = 0, fw_patch = 0;
  std::uint32_t sample_period_us = 0;
  double command_min = 0.0, command_max = 0.0;
  double command_rate_max = 0.0;   // |Δcommand| per second; 0: none
  int watchdog_ms = 0;
  double cal_gain = 0.0, cal_offset = 0.0;

  double sample_period_s() const { return static_cast<double>(sample_period_us) * 1e-6; }
  static RigHello from(const rig_hello& h);
  rig_hello to_wire() const;
};

enum class RigFaultKind {
  timeout,        // no sample (or no HELLO) within the timeout
  disconnected,   // the link reported EOF or an I/O error
  rig_fault,      // the rig sent FAULT (rig_code() says which)
  sequence_gap,   // a sample never arrived (seq jumped)
  protocol,       // an unexpected message (HELLO mid-run: the rig restarted) or a send that failed
};
const char* fault_kind_name(RigFaultKind kind);

class RigFault : public std::runtime_error {
 public:
  RigFault(RigFaultKind kind, std::string message, std::uint8_t rig_code = RIG_FAULT_NONE)
      : std::runtime_error(std::move(message)), kind_(kind), rig_code_(rig_code) {}
  RigFaultKind kind() const { return kind_; }
  // The rig's rig_fault_code for kind() == rig_fault (RIG_FAULT_NONE otherwise).
  std::uint8_t rig_code() const { return rig_code_; }

 private:
  RigFaultKind kind_;
  std::uint8_t rig_code_;
};

// Sends HELLO_REQUEST and waits for HELLO (skipping heartbeats and anything else). Resends the
// request every 200 ms until the timeout. Throws RigFault (timeout, disconnected).
RigHello handshake(SerialLink& link, Clock::duration timeout = std::chrono::seconds(2));

struct RigPlantOptions {
  // How long apply() waits for the next SAMPLE after sending its COMMAND, and start() for
  // SAMPLE 0 (start() waits at least 250 ms). Default: 3 sample periods, at least 5 ms (a loaded
  // Linux host delays a pty's data by a few ms now and then).
  std::optional<Clock::duration> missing_sample_timeout;
  // Latencies are recorded into a buffer reserved for this many samples (more still fit; the
  // buffer then grows).
  std::size_t latency_reserve = 1 << 16;
};

// Sample-in → command-out latency of the run so far: from the arrival of a SAMPLE (its last byte
// decoded on the reader thread) to the return of the write of the COMMAND answering it.
struct LatencySummary {
  std::size_t count = 0;
  double p50_s = 0.0, p99_s = 0.0, max_s = 0.0, mean_s = 0.0;
};

class RigPlant final : public control::Plant {
 public:
  // `link` must stay open and outlive the plant. Throws control::ParameterError when the rig's
  // preset differs from the config's, when sample_time_s differs from the rig's sample period
  // (more than 0.5 µs), or when the rig's command range is empty or not finite.
  RigPlant(SerialLink& link, const RigHello& hello, const RigConfig& config, double sample_time_s,
           const RigPlantOptions& options = {});
  ~RigPlant() override;

  std::span<const std::string> state_names() const override { return {}; }
  int gap_index() const override { return -1; }
  double sample_time_s() const override { return Ts_; }
  // Sends START (after dropping queued messages), waits for SAMPLE 0, returns its measurement.
  control::Measurement start() override;
  // The command as the rig will get it: clamped to the rig's range and rate limit (a
  // non-finite one holds the last command). The Loop records this value and counts the clamp.
  double limit_command(double command, bool* limited) override;
  // Saturates the command to the rig's range (and rate limit), sends COMMAND for the current
  // sample, waits for the next one. A command clamped here or by limit_command counts once in
  // saturations(). Throws RigFault (see above).
  control::Measurement apply(double command) override;
  std::span<const double> true_state() const override { return {}; }

  // Sends SAFE (reason: the rig_fault_code the server saw; SAFE_REQUESTED for a normal end).
  // Best effort: a send that fails is ignored (returns false). Ends the run: apply() throws
  // until the next start().
  bool safe(std::uint8_t reason = RIG_FAULT_SAFE_REQUESTED);

  const RigHello& hello() const { return hello_; }
  const RigConfig& config() const { return config_; }
  Clock::duration missing_sample_timeout() const { return timeout_; }
  bool running() const { return running_; }
  // The current sample's seq (the last SAMPLE received) and its arrival time.
  std::uint32_t seq() const { return seq_; }
  Clock::time_point last_sample_arrival() const { return last_arrival_; }
  long samples_received() const { return samples_; }
  long commands_sent() const { return commands_; }
  // Commands the driver clamped to the rig's range or rate limit before sending them.
  long saturations() const { return saturations_; }
  // The value last sent in a COMMAND (after saturation); NaN before the first.
  double last_command() const { return last_command_; }
  // Messages ignored during a run: heartbeats, stale or duplicate samples.
  long ignored_messages() const { return ignored_; }
  // The measurement of the last sample's raw counts and flags.
  const rig_sample& last_sample() const { return last_sample_; }
  // Per-sample latency, s, one entry per COMMAND sent, in order; and its summary.
  std::span<const double> latencies_s() const { return latencies_; }
  LatencySummary latency_summary() const;
  // The part of each latency spent in the COMMAND's write(2) (the pty or the USB serial
  // driver), s, one entry per COMMAND sent; and its summary.
  std::span<const double> write_times_s() const { return write_times_; }
  LatencySummary write_time_summary() const;

 private:
  control::Measurement measurement_of(const rig_sample& s) const;
  [[noreturn]] void fail(RigFaultKind kind, const std::string& message, std::uint8_t rig_code = RIG_FAULT_NONE,
                         std::uint8_t safe_reason = RIG_FAULT_INTERNAL);
  // Waits for SAMPLE `expected`; returns it, or fails.
  rig_sample wait_sample(std::uint32_t expected, Clock::duration timeout);

  SerialLink& link_;
  RigHello hello_;
  RigConfig config_;
  double Ts_;
  Clock::duration timeout_;
  bool running_ = false;
  std::optional<RigFault> fault_;   // the run's fault, rethrown by apply()
  std::uint32_t seq_ = 0;
  Clock::time_point last_arrival_{};
  rig_sample last_sample_{};
  long samples_ = 0, commands_ = 0, saturations_ = 0, ignored_ = 0;
  double clamp(double command, bool* clamped) const;
  double last_command_;
  bool limited_pending_ = false;   // limit_command clamped the command apply() is about to send
  std::vector<double> latencies_, write_times_;
};

}  // namespace maglev::rig
