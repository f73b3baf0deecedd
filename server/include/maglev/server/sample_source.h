// Where a session's samples come from: the plant its Loop runs on, and who paces it.
//
// A session (lab_session.h) runs the core's Loop on the plant a SampleSource gives it. Two
// pacings exist:
//   - wall_clock: the twin. The plant answers at once, so the scheduler (scheduler.h) steps the
//     loop whenever samples are due on the wall clock (sample k at t0 + k·Ts of running time).
//   - remote: a physical rig (docs/rig-station.md). The loop runs on the rig's station (this
//     server's own, in its process, or a rig station elsewhere); its
//     samples arrive already taken and the session records them (LabSession::remote_rows); the
//     session's start, stops and changes go to the station (remote_start, remote_stop,
//     remote_change), which applies them at a sample it chooses and reports back.
// A source that can hold its plant still (the twin) can pause; a rig cannot.
#pragma once

#include "maglev/config/experiment.h"
#include "maglev/control/plant.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>

namespace maglev::server {

class LabSession;

class SampleSource {
 public:
  enum class Pacing { wall_clock, remote };
  virtual ~SampleSource() = default;

  virtual Pacing pacing() const = 0;
  // The rig the run is stored as coming from: "sim:<preset>" or the physical rig's id.
  virtual std::string rig_id() const = 0;
  // The plant the session's loop runs on; the session takes it once, when it is built.
  virtual std::unique_ptr<control::Plant> take_plant() = 0;
  // The command range the rig applies (told to viewers in the hello), when it has its own.
  virtual std::optional<std::pair<double, double>> command_range() const { return std::nullopt; }
  // Counters of the source merged into the run's metrics when it ends (a rig's link counters).
  virtual nlohmann::json extra_metrics() const { return nullptr; }
  // Why a running session on this source cannot pause, or "" when it can.
  virtual std::string pause_refusal() const { return ""; }
  // A remote source: what the session asks of the station that runs its loop. Called with the
  // session's lock held: they queue and return.
  // remote_start returns false when the station cannot be reached now (the session then ends).
  // samples_total and columns: the run's length and its trace's width (what an upload must fit).
  virtual bool remote_start(std::int64_t /*run_id*/, const std::string& /*session_id*/,
                            const nlohmann::json& /*document*/, std::int64_t /*samples_total*/,
                            std::int64_t /*columns*/, std::weak_ptr<LabSession> /*session*/) {
    return false;
  }
  virtual void remote_stop(std::int64_t /*run_id*/, const std::string& /*reason*/) {}
  virtual void remote_change(std::int64_t /*run_id*/, std::int64_t /*change_seq*/, const nlohmann::json& /*change*/) {}
};

// The simulated twin of the experiment's preset (sim::make_simulated_rig), paced by the wall clock.
std::unique_ptr<SampleSource> twin_source(const config::Experiment& experiment);

}  // namespace maglev::server
