// The rig station's side of the link (docs/rig-station.md): the rigs of its rig file, the core's
// Loop of each session run next to its rig, and the spool that keeps everything a run produced
// until the lab server has stored it.
//
// One thread per rig owns its serial device (as RigManager's do on the server): it configures
// the rig, watches its heartbeats while idle, and runs a session when the server starts one:
// the expanded experiment document is parsed again here, the Loop runs on the rig's RigPlant
// with the rig's own pacing, and stops and live changes asked by the server are applied at the
// next sample boundary the rig thread reaches, which the station reports (changed, ended).
// Safety stays local: the firmware's watchdog, the driver's missing-sample timeout, its range
// and rate clamps, and the link's grace period: a run whose uplink has been down for grace_s
// ends (stopped, the reason says so) and the rig gets SAFE.
//
// Every message about a run (started, changed, change_refused, chunk, ended) is first written
// to the spool, a SQLite file, under a sequence number; it is sent while the link is up and
// deleted only when the server acknowledges that number (ack). After a reconnect everything not
// acknowledged is sent again in order; the server takes a repeated message as already done.
#pragma once

#include "maglev/rig/rig_config.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace maglev::server {

struct StationRunnerOptions {
  std::filesystem::path spool = "maglev-station-spool.sqlite";
  double grace_s = 2.0;               // uplink down this long: the run ends and the rig goes safe
  // The server's ping period: a link that is up but silent for this plus grace_s is taken as
  // lost (a half-open connection). 0: never (a link in the same process).
  double server_silence_s = 5.0;
  double chunk_interval_s = 0.05;     // a run's samples go up in chunks this often
  double sample_timeout_periods = 3;  // the driver's missing-sample timeout, in sample periods (at least 5 ms)
  int realtime_priority = 0;          // SCHED_FIFO priority of the rig threads (0: none)
  std::size_t window = 256;           // messages sent and not yet acknowledged, at most
  std::function<void(const std::string&)> log;   // one line per event (stderr when empty)
};

class StationRunner {
 public:
  // Thread-safe and non-blocking: hands a text message to the link.
  using Send = std::function<void(std::string text)>;

  // Opens (creating) the spool and starts one thread per rig. Throws std::runtime_error when the
  // spool cannot be opened.
  StationRunner(std::vector<rig::RigConfig> rigs, StationRunnerOptions options);
  ~StationRunner();   // shutdown()
  StationRunner(const StationRunner&) = delete;
  StationRunner& operator=(const StationRunner&) = delete;

  // The rigs as the hello and the rigs message give them: [{id, preset}] and the full state.
  nlohmann::json rig_list() const;
  nlohmann::json rigs_message() const;

  // The link is up (welcomed): the spool's unacknowledged messages go out first, then new ones.
  void link_up(Send send);
  // The link is gone: nothing is sent until the next link_up; running sessions get grace_s.
  void link_down();
  // A message of the server. Returns "" or why it is refused (the caller ends the link).
  std::string on_message(const std::string& text);
  // A frame from the server that is not a message (a ping): the link is alive.
  void heard();

  // Messages in the spool not acknowledged yet.
  std::int64_t spooled() const;
  // The sample→command latency of the last run that ended on `rig` (p50, p99, max, count), or
  // null: what bench/rig_latency_benchmark reads through a station.
  nlohmann::json last_latency(const std::string& rig) const;

  // The link counters of a rig's serial line (frames, CRC and framing errors, ...), or null
  // while it is not connected: for the instructors' view of a rig in the same process.
  nlohmann::json rig_link(const std::string& rig) const;

  // Stops every session (stopped, with `reason`), the rigs go safe, what they spooled is sent
  // while the link is up, threads end.
  void shutdown(const std::string& reason = "the rig station shut down");

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace maglev::server
