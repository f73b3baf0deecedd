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
// for its viewers.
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
  void track(std::int64_t run_id, std::int64_t station_id, std::weak_ptr<LabSession> session);

 private:
  struct Upload {
    std::int64_t station_id = 0;
    std::int64_t rows = 0;             // rows stored or queued for the store
    std::set<std::int64_t> changes;    // change samples recorded (or queued)
    bool ended = false;
    bool foreign = false;              // not a running run of this station: acknowledged, dropped
  };
  struct Link {
    std::string name;
    std::uint64_t serial = 0;
    Send send;
  };
  // The run's upload state (read from the store the first time the run is seen; the mutex is
  // not held meanwhile).
  Upload& upload_of(std::int64_t station_id, std::int64_t run_id, std::unique_lock<std::mutex>& lock);
  void ack_after(StoreWriter::Job job, std::int64_t station_id, std::int64_t seq);
  std::shared_ptr<LabSession> live(std::int64_t run_id);

  Store& store_;
  StoreWriter& writer_;
  mutable std::mutex mutex_;
  std::map<std::int64_t, Link> links_;
  std::map<std::int64_t, Upload> uploads_;
  std::map<std::int64_t, std::pair<std::int64_t, std::weak_ptr<LabSession>>> sessions_;   // run → station, session
};

}  // namespace maglev::server
