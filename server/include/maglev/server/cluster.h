// This server as one of several on one database (docs/scale-out.md). ClusterMember registers
// the server with a lease and keeps it: a housekeeping thread (mlab-cluster) renews the lease
// every third of lease_s and reaps the servers whose lease ran out (their live runs end as
// aborted, their grading jobs are queued again, their sessions forgotten). It also answers where
// a session lives: a request for a session another live server holds is proxied there
// (server.cpp) over that server's internal_url.
#pragma once

#include "maglev/server/cluster_store.h"
#include "maglev/server/options.h"
#include "maglev/server/store.h"

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <vector>
#include <thread>

namespace maglev::server {

// The header a server adds to a request it proxies to another: the receiver answers it itself
// and never proxies it again.
inline constexpr const char* kHopHeader = "X-Maglev-Hop";

// host and port of an http://host:port internal address (no path, no https), or nullopt.
struct InternalAddress {
  std::string host;
  unsigned short port = 0;
};
std::optional<InternalAddress> parse_internal_url(const std::string& url);

// Why a server id is refused ("" when it is fine): 1 to 64 of A-Z a-z 0-9 . _ -.
std::string check_server_id(const std::string& id);

// A new server id: the host name (cut to 40 characters) and 8 random hex digits.
std::string generate_server_id();

class ClusterMember {
 public:
  using Log = std::function<void(const std::string&)>;
  // options.server_id must be set (LabServer sets it). Nothing is written before recover().
  ClusterMember(Store& store, const ServerOptions& options, Log log);
  ~ClusterMember();   // stop()
  ClusterMember(const ClusterMember&) = delete;
  ClusterMember& operator=(const ClusterMember&) = delete;

  // At start-up, before any session: the runs, jobs and sessions that servers no longer alive
  // left behind are ended or queued again. `alone`: no other server can share the database
  // (SQLite), so every server registered before this one is dead whatever its lease says;
  // else (PostgreSQL) only those whose lease ran out. Returns the runs it aborted.
  int recover(bool alone);
  // Before start(): this server's own rigs (--rigs), recorded as served here at start (and again
  // when it registers anew) so that the other servers proxy their requests here.
  void set_own_rigs(std::vector<std::string> rigs) { own_rigs_ = std::move(rigs); }
  // Registers this server at `internal_url` and starts renewing and reaping.
  void start(const std::string& internal_url);
  // A clean stop: renewing ends and the server's row goes (its sessions were ended first).
  void stop();

  const std::string& id() const { return id_; }
  double lease_s() const { return lease_s_; }
  // The live session `session_id` when another server with a running lease holds it.
  std::optional<LiveSessionRecord> held_elsewhere(const std::string& session_id);
  // One round of the housekeeping thread (for tests): renew, then reap.
  void housekeep();

 private:
  void reap(std::int64_t now_ms);

  Store& store_;
  std::string id_;
  double lease_s_;
  Log log_;
  std::string internal_url_;
  std::vector<std::string> own_rigs_;
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stopping_ = false;
  bool registered_ = false;
  std::thread thread_;
};

}  // namespace maglev::server
