// What the lab servers sharing one database know of each other (migrations/0007_cluster.sql,
// docs/scale-out.md): each server's lease, and which server holds each live session. Reached as
// Store::cluster(); the implementation (both engines) is sql_cluster_store.cpp. Every method
// throws StoreError. A lone SQLite server uses it too: its own lease, and at its next start the
// lease of the server it was before.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace maglev::server {

struct ServerRecord {
  std::string id;
  std::string internal_url;       // where the other servers reach it
  std::string software_version;
  std::int64_t started_at_ms = 0;
  std::int64_t lease_until_ms = 0;
};

struct LiveSessionRecord {
  std::string id;
  std::string server_id;
  std::string internal_url;       // the holding server's
  std::int64_t lease_until_ms = 0;  // the holding server's lease
  std::int64_t owner_id = 0;
  std::optional<std::int64_t> run_id;
  std::int64_t created_at_ms = 0;
  std::optional<std::int64_t> ended_at_ms;  // set when the session ended (its server still knows it)
};

// What reaping a dead server did.
struct ReapResult {
  int runs_aborted = 0;
  int jobs_requeued = 0;
  int sessions = 0;
};

// How a session that is no longer live ended: its run's outcome and reason.
struct EndedSession {
  std::int64_t run_id = 0;
  std::int64_t owner_id = 0;
  std::string outcome;
  std::string reason;
  std::int64_t samples_done = 0;
};

class ClusterStore {
 public:
  virtual ~ClusterStore() = default;

  // -- servers ---------------------------------------------------------------------------------
  // Registers the server (its id new at every start) with its lease.
  virtual void register_server(const ServerRecord& server) = 0;
  // Extends the lease; false when the row is gone: the others declared this server dead.
  virtual bool renew_lease(const std::string& server_id, std::int64_t lease_until_ms) = 0;
  // A clean stop: the row and the server's live sessions go (its runs were ended already).
  virtual void deregister_server(const std::string& server_id) = 0;
  virtual std::vector<ServerRecord> servers() = 0;
  // The servers whose lease ended at or before now_ms.
  virtual std::vector<std::string> expired_servers(std::int64_t now_ms) = 0;
  // A server whose lease ended: in one transaction, its running runs become aborted with
  // `reason` (samples_done: what its chunks hold), its running grading jobs queued again, its
  // live sessions and its row removed. Only while its lease is still expired at now_ms, so
  // each dead server is reaped once, by one server, and a server that renewed meanwhile is not.
  virtual ReapResult reap_server(const std::string& server_id, const std::string& reason, std::int64_t now_ms) = 0;
  // Runs left running by no server that is registered (made before servers had leases, or by
  // a server whose row is gone) and not on a rig station (a station's upload ends those):
  // aborted with `reason`. Returns how many.
  virtual int abort_orphaned_runs(const std::string& reason, std::int64_t now_ms) = 0;

  // -- live sessions -----------------------------------------------------------------------------
  // Records a live session of owner_id held by server_id, unless the owner already holds
  // max_per_user live sessions (not ended) on servers whose lease runs at now_ms: then nothing is written
  // and the count is returned (else nullopt). One write transaction: two servers admitting the
  // same user at once cannot both pass.
  virtual std::optional<std::int64_t> add_live_session(const std::string& session_id, const std::string& server_id,
                                                       std::int64_t owner_id, std::int64_t max_per_user,
                                                       std::int64_t now_ms) = 0;
  virtual void set_live_session_run(const std::string& session_id, std::int64_t run_id) = 0;
  // The session ended: it no longer counts (its server keeps answering for it a while).
  virtual void end_live_session(const std::string& session_id, std::int64_t now_ms) = 0;
  // Its server forgot it.
  virtual void remove_live_session(const std::string& session_id) = 0;
  // The live session and its server (whatever the server's lease says: the caller decides).
  virtual std::optional<LiveSessionRecord> find_live_session(const std::string& session_id) = 0;
  // Live sessions (not ended) on servers whose lease runs at now_ms, of one owner or of all.
  virtual std::vector<LiveSessionRecord> live_sessions(std::optional<std::int64_t> owner_id, std::int64_t now_ms) = 0;
  // -- rig station links (one server holds a station's link at a time) -------------------------
  // Takes the link of station_id for server_id, unless another server with a running lease
  // holds it: then nothing is written and that server's id is returned (else nullopt). One
  // write transaction: two servers taking the same station at once cannot both get it.
  virtual std::optional<std::string> claim_station_link(std::int64_t station_id, const std::string& server_id,
                                                        std::int64_t now_ms) = 0;
  // The link ended on server_id (another server's claim since stays).
  virtual void release_station_link(std::int64_t station_id, const std::string& server_id) = 0;
  // The server with a running lease that holds the link of the station named station_name.
  virtual std::optional<ServerRecord> station_link_holder(const std::string& station_name, std::int64_t now_ms) = 0;
  // -- the servers' own rigs (--rigs; migrations/0008_rig_queues.sql) -----------------------------
  // server_id serves these rigs from now on (taking over any another server served).
  virtual void serve_rigs(const std::string& server_id, const std::vector<std::string>& rigs) = 0;
  // The server with a running lease that serves the own rig of this id.
  virtual std::optional<ServerRecord> rig_server(const std::string& rig, std::int64_t now_ms) = 0;
  // The servers with a running lease other than `except` that hold a station's link or serve
  // own rigs: those whose rigs GET /api/rigs gathers.
  virtual std::vector<ServerRecord> servers_with_rigs(const std::string& except, std::int64_t now_ms) = 0;

  // How the session of this id ended (its run is no longer running), or nullopt.
  virtual std::optional<EndedSession> ended_session(const std::string& session_id) = 0;
};

}  // namespace maglev::server
