// The physical rigs of the lab and their queues: those of the server's own rig file (--rigs,
// docs/rig.md) and those of the rig stations (docs/rig-station.md, addressed as rig@station).
//
// Every rig session runs the same way: its loop runs on a rig station, next to the rig (a
// StationRunner: one thread per rig owns its serial device, configures it, watches it while
// idle, and runs the session's Loop on its RigPlant). The server's own rigs are a rig station
// in this process, linked by function calls; a rig station elsewhere is linked by its WebSocket
// (server.cpp's StationSocket). Here the session is a StationSource's (Pacing::remote): its
// samples come up the link, are streamed to its viewers and stored by the StationHub, and its
// start, stops and changes go down the link. A rig whose device is absent, unplugged or silent
// is shown offline with why (its station retries it every second); it never stops the server.
//
// Safety, on the station's side: a missing sample (rig_sample_timeout_periods), a fault the rig
// reports or a vanished device ends the run with outcome fault and the reason, and the rig is
// told to go safe; every command is clamped to the rig's declared range (and rate) by the
// driver, the clamps counted in the run's metrics (rig_commands_clamped). On the server's side:
// a session whose last viewer has been gone rig_viewer_timeout_s is stopped (LabSession).
//
// Sharing: one session per rig at a time; a RigQueue per rig grants slots first come, first
// served (slot_s of the rig's config; released early when its holder leaves or is idle for
// rig_idle_s); a session on a rig needs the caller to hold its slot; with gating, also a
// completed run of the same experiment on the simulated twin without contact events.
// Instructors see the queue, end a slot, and take a rig out of (or back into) service. A
// station whose link is gone shows its rigs offline with the reason and takes no new session.
//
// Shared state: a rig's queue and whether it is in service are kept in the database
// (StationStore::rig_queue, migrations/0008_rig_queues.sql), not only here. Every change is one
// write transaction that reads the stored state, changes it and stores it; reads refresh this
// server's copy (at once for a request, every second in the background). So the servers of a
// cluster share one queue per rig, and a queue outlives the server that held the rig: when a
// station's link moves to another server (its holder died), that server goes on with the same
// queue and slot (a holder without a session there is idle from then on).
#pragma once

#include "maglev/rig/rig_config.h"
#include "maglev/server/station_hub.h"
#include "maglev/server/station_link.h"
#include "maglev/server/station_runner.h"
#include "maglev/server/rig_queue.h"
#include "maglev/server/session_manager.h"
#include "maglev/server/store.h"

#include <nlohmann/json.hpp>

#include <atomic>
#include <functional>
#include <map>
#include <thread>
#include <memory>
#include <string>
#include <vector>

namespace maglev::server {

class RigManager {
 public:
  // Starts this server's own rig station for `rigs` (none: no station in this process).
  RigManager(std::vector<rig::RigConfig> rigs, SessionManager& sessions, Store& store, const ServerOptions& options);
  ~RigManager();   // shutdown()
  RigManager(const RigManager&) = delete;
  RigManager& operator=(const RigManager&) = delete;

  // Every rig as `viewer` may see it (docs/rig.md: state, queue position, wait; the queue's
  // names for instructors).
  nlohmann::json list(const User& viewer);
  nlohmann::json describe(const User& viewer, const std::string& rig_id);
  // Each throws DomainError: not_found for an unknown rig, conflict when the action does not
  // apply now, forbidden for a student doing an instructor's action.
  nlohmann::json join(const User& user, const std::string& rig_id);
  nlohmann::json leave(const User& user, const std::string& rig_id);
  nlohmann::json end_slot(const User& instructor, const std::string& rig_id);
  nlohmann::json set_in_service(const User& instructor, const std::string& rig_id, bool in_service);

  // A real-time session of a parsed experiment on the rig: the caller must hold the rig's slot
  // (and pass its gating); the rig must be online, in service and free, its preset and sample
  // period the experiment's. Throws DomainError, or config::ConfigError naming the field (the
  // preset, the sample time) the rig does not run.
  std::shared_ptr<LabSession> create_session(const User& user, const std::string& rig_id, config::Experiment experiment,
                                             bool start);

  // Whether this server serves the rig of this id (its own rig, or a station rig it knows).
  bool has(const std::string& rig_id) const;
  // The ids of this server's own rigs (--rigs): in a cluster, their requests are proxied here.
  std::vector<std::string> own_rig_ids() const;

  // Ends the own rigs' sessions (stopped, "server shut down"; their rigs get SAFE), stops the
  // threads.
  void shutdown();

  // ---- the rig stations' links (server.cpp's StationSocket).
  // A station's link was welcomed: its rigs (from its hello) appear, offline until it reports
  // their state; `send` reaches the link.
  void station_connected(std::int64_t station_id, const std::string& name, const StationHello& hello,
                         std::uint64_t serial, StationHub::Send send);
  // A message of the station after its hello. Returns "" or why it is refused (the link ends).
  std::string station_message(std::int64_t station_id, std::uint64_t serial, const std::string& text);
  // The link of that serial ended: its rigs go offline with the reason, its live sessions end.
  void station_gone(std::int64_t station_id, std::uint64_t serial, const std::string& reason);

 private:
  struct Rig;
  Rig& find(const std::string& id);
  // The rig rig@station, made (offline) when it is new; null when the station already has 64.
  // With rigs_mutex_ held.
  Rig* station_rig(std::int64_t station_id, const std::string& station, const std::string& rig, const std::string& preset);
  void housekeeping();   // the stations' rigs: ended sessions, slots run out (a thread)
  void load_stations();  // the rigs of the registered stations' last hellos, those not listed yet
  std::vector<Rig*> all_rigs() const;
  nlohmann::json describe_locked(const Rig& r, const User& viewer) const;
  void release(Rig& r, const RigQueue::Release& why);   // with r.mutex held
  // With r.mutex held: the stored queue read again (`fresh`: now; else when this copy is older
  // than a second); a session that has ended leaves the rig (and, ended for want of a viewer,
  // its holder's slot); a slot that ran out is released; a session whose slot ended on
  // another server is stopped. Throws StoreError when the store fails.
  void settle(Rig& r, bool fresh);
  // With r.mutex held: `edit` changes r.queue and r.in_service inside one write transaction on
  // the stored state (read first). When the store fails, r is left as it was and StoreError is
  // thrown; what `edit` throws (a DomainError) leaves both unchanged and comes through.
  void change(Rig& r, const std::function<void()>& edit);
  void refresh(Rig& r, bool fresh);
  bool passed_gating(const User& user, const nlohmann::json& expanded_document, const std::string& preset);

  SessionManager& sessions_;
  Store& store_;
  ServerOptions options_;
  mutable std::mutex rigs_mutex_;   // the list (a station's new rig is added while others run)
  std::vector<std::unique_ptr<Rig>> rigs_;
  std::atomic<bool> stopping_{false};
  StationHub hub_;
  // This server's own rigs (--rigs): a rig station in this process, its link function calls.
  static constexpr std::int64_t kOwnStation = -1;
  std::unique_ptr<StationRunner> own_station_;
  std::mutex stations_mutex_;
  std::map<std::int64_t, std::pair<std::uint64_t, std::string>> station_links_;   // each station's live link: serial, name
  std::thread housekeeping_;
};

}  // namespace maglev::server
