// The server's side of the rig stations' links (docs/rig-station.md): what it sends each
// connected station, the live sessions whose loops run on a station, and the uploads that store
// a station's runs.
//
// Everything a station says about a run (started, changed, change_refused, chunk, ended) is
// stored from here, through the store writer, whether or not a live session still exists for
// the run (after a reconnect, after a server restart), and acknowledged (ack with the station's
// seq) only once it is committed: the station keeps it in its spool until then. A repeated
// message is taken as done (a chunk's rows already stored are skipped, a change already recorded
// at its sample is not recorded again, a run that has ended is not ended again), so an upload
// repeated after a reconnect is harmless. A live session gets the rows, changes and end too,
// for its viewers. A run the station still runs with no live session here (its link dropped
// and came back within the grace period, or the server restarted) is told to stop: nobody
// could watch or stop it.
//
// Bounds: a station has at most kMaxInFlight messages queued for the store (past it its link is
// ended, saying why); rows past a run's planned samples and chunks of another width than the
// run's are dropped; an upload's state is kept per (station, run) and forgotten once its end is
// stored.
#pragma once

#include "maglev/server/station_link.h"
#include "maglev/server/store.h"
#include "maglev/server/store_writer.h"

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <utility>
#include <string>

namespace maglev::server {

class LabSession;

class StationHub {
 public:
  // Thread-safe and non-blocking: hands a text message to the station's link.
  using Send = std::function<void(std::string text)>;

  StationHub(Store& store, StoreWriter& writer);

  // A station's link was welcomed (serial: the registry's number of that link).
  void connected(std::int64_t station_id, const std::string& name, std::uint64_t serial, Send send);
  // Its link of that serial is gone: its live sessions end (LabSession::remote_lost).
  void gone(std::int64_t station_id, std::uint64_t serial, const std::string& reason);
  // A message about a run. Returns "" or why it is refused (the link is then ended).
  std::string message(std::int64_t station_id, std::uint64_t serial, const StationMessage& m);
  // Sends to the station's link; false when it has none now.
  bool send(std::int64_t station_id, std::string text);
  bool connected(std::int64_t station_id) const;

  // A live session of `station_id`'s rig whose loop the station runs (the run id is the key of
  // every message about it).
  void track(std::int64_t run_id, std::int64_t station_id, std::weak_ptr<LabSession> session, std::int64_t samples_total,
             std::int64_t columns);
  // Forgets every link (the server is going down): later sends go nowhere.
  void close_all();

  static constexpr std::int64_t kMaxInFlight = 4096;

 private:
  struct Upload {
    std::int64_t rows = 0;             // rows stored or queued for the store
    std::int64_t planned = 0;          // the run's samples
    std::int64_t columns = 0;          // its trace's width
    std::set<std::pair<std::int64_t, std::string>> changes;   // (sample, change) recorded or queued
    bool ended = false;                // its end stored or queued
    bool foreign = false;              // not a running run of this station: acknowledged, dropped
    bool stop_sent = false;            // told to stop (no live session here)
  };
  using Key = std::pair<std::int64_t, std::int64_t>;   // station, run
  struct Link {
    std::string name;
    std::uint64_t serial = 0;
    Send send;
  };
  // The run's upload state (read from the store the first time the run is seen; the mutex is
  // not held meanwhile).
  // Null when the run does not exist (nothing is kept of it).
  Upload* upload_of(std::int64_t station_id, std::int64_t run_id, std::unique_lock<std::mutex>& lock);
  // Queues the job; the station's seq is acknowledged once it is committed. `ends` forgets the
  // upload then (its end is stored).
  // `ended`: the session of a run whose end this job stores; told once it is stored (or given up).
  void ack_after(StoreWriter::Job job, std::int64_t station_id, std::int64_t run_id, std::int64_t seq, bool ends = false,
                 std::weak_ptr<LabSession> ended = {});
  std::shared_ptr<LabSession> live(std::int64_t run_id);

  Store& store_;
  StoreWriter& writer_;
  mutable std::mutex mutex_;
  std::map<std::int64_t, Link> links_;
  std::map<Key, Upload> uploads_;
  std::map<std::int64_t, std::int64_t> in_flight_;   // station → its messages queued for the store
  std::map<std::int64_t, std::pair<std::int64_t, std::weak_ptr<LabSession>>> sessions_;   // run → station, session
};

}  // namespace maglev::server
