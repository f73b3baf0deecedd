// A physical rig as the one who holds it sees it: its link and its lifecycle, after
// ros2_control's SystemInterface (on_configure / on_activate / on_deactivate, read / write):
//
//   unconfigured ──configure()──▶ inactive ──activate()──▶ active
//        ▲                        │  ▲                      │
//        └──── the link is lost ──┘  └─────deactivate()─────┘
//
// - configure(): opens the serial link and does the handshake (HELLO_REQUEST → HELLO), and
//   checks that the rig is the preset the rig file says.
// - watch(): while inactive, the rig's heartbeats say it is there; silence or a lost link makes
//   the device unconfigured again, with the reason.
// - activate(): the control::Plant of one run at the rig's sample time; the Loop's read and
//   write are that plant's start() and apply() (rig_plant.h).
// - deactivate(): SAFE (through the run's plant, or a SAFE message when no run was active); a
//   link lost meanwhile makes the device unconfigured.
//
// The state may be read from any thread (hello(), configured(), state_reason()). configure,
// watch, wait_connected and deactivate are for the one thread that drives the rig; activate may
// come from another (the request that creates a session) while that thread watches, but the
// owner must not let activate and deactivate overlap (RigManager holds its rig's lock for both).
#pragma once

#include "maglev/control/plant.h"
#include "maglev/rig/rig_config.h"
#include "maglev/rig/rig_plant.h"
#include "maglev/rig/serial_link.h"

#include <chrono>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

namespace maglev::rig {

class RigDevice {
 public:
  explicit RigDevice(RigConfig config);
  ~RigDevice();
  RigDevice(const RigDevice&) = delete;
  RigDevice& operator=(const RigDevice&) = delete;

  const RigConfig& config() const { return config_; }

  // Opens the link and does the handshake. Returns "" when the rig is there (inactive now), or
  // why not (it stays unconfigured): the device cannot be opened, no HELLO in time, another preset.
  std::string configure(Clock::duration handshake_timeout = std::chrono::seconds(1));

  // Inactive: waits up to `wait` for the rig's next message. Returns "" while the rig is there,
  // or why it is lost (no message for `heartbeat_timeout`, or the link went away): the device
  // is then unconfigured.
  std::string watch(Clock::duration wait, Clock::duration heartbeat_timeout = std::chrono::seconds(1));

  // Before a run starts: waits up to `wait` for a message, dropping it. False when the link went
  // away (link_lost_reason() says why).
  bool wait_connected(Clock::duration wait);

  // The plant of one run (it keeps the link alive for as long as it lives). Throws
  // control::ParameterError when the sample time is not the rig's or its command range is empty.
  std::unique_ptr<control::Plant> activate(double sample_time_s, const RigPlantOptions& options);
  // The active run's driver (its counters and latency), or null.
  RigPlant* active_driver() const { return active_; }

  // The run's plant was destroyed before its run started (its session was not admitted): the
  // device is inactive again. Nothing is sent: an unstarted plant drives nothing.
  void forget_run() { active_ = nullptr; }

  // Ends the run (if any) safe: SAFE through its plant, or a SAFE message. Best effort: a link
  // that is gone cannot carry it (the firmware's watchdog then zeroes the output). A link lost
  // meanwhile makes the device unconfigured; returns its reason, or "".
  std::string deactivate();

  bool configured() const;
  std::optional<RigHello> hello() const;
  // Why the device is unconfigured ("not connected yet" before the first configure()).
  std::string state_reason() const;
  std::string link_lost_reason() const;
  // The link's counters (frames, CRC and framing errors ...), or nullopt while unconfigured.
  std::optional<LinkCounters> link_counters() const;

 private:
  void unconfigure(const std::string& reason);

  RigConfig config_;
  mutable std::mutex mutex_;              // link_, hello_ and reason_, for readers on other threads
  std::shared_ptr<SerialLink> link_;
  std::optional<RigHello> hello_;
  std::string reason_ = "not connected yet";
  Clock::time_point last_message_{};
  RigPlant* active_ = nullptr;            // the driver of the active run (owned by its plant)
};

}  // namespace maglev::rig
