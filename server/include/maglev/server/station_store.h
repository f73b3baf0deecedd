// What the lab keeps of its rig stations (migrations/0006_rig_stations.sql,
// docs/rig-station.md): one row per registered station, with a hash of its token. Reached as
// Store::stations(); the implementation (both engines) is sql_station_store.cpp. Every method throws
// StoreError.
#pragma once

#include "maglev/server/store.h"

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace maglev::server {

struct RigStation {
  std::int64_t id = 0;
  std::string name;
  std::int64_t created_at_ms = 0;
  std::optional<std::int64_t> revoked_at_ms;
  std::optional<std::int64_t> last_seen_at_ms;
  std::string last_hello;   // JSON text, "" before its first link
};

// A station name: 1 to 40 of a-z, 0-9 and '-', starting with a letter or digit (it is the first
// part of a rig's address, station/rig, and of URLs). "" when it is one, else why not.
std::string check_station_name(const std::string& name);

class StationStore {
 public:
  virtual ~StationStore() = default;
  // Throws StoreError saying "already registered" for a name in use (revoked ones included).
  virtual std::int64_t create_station(const std::string& name, const std::string& token_hash, std::int64_t now_ms) = 0;
  virtual std::vector<RigStation> list_stations() = 0;   // by name
  virtual std::optional<RigStation> find_station(std::int64_t id) = 0;
  // The station the token of this hash signs in: registered and not revoked.
  virtual std::optional<RigStation> station_of_token(const std::string& token_hash) = 0;
  // Revokes it (its token stops working at once); false when there is no such live station.
  virtual bool revoke_station(std::int64_t id, std::int64_t now_ms) = 0;
  virtual void station_seen(std::int64_t id, const std::string& hello_json, std::int64_t now_ms) = 0;

  // ---- the rigs' queues (migrations/0008_rig_queues.sql), shared by a cluster's servers.
  // The stored state of the rig's queue (JSON text), "" when none is stored.
  virtual std::string rig_queue(const std::string& rig) = 0;
  // In one write transaction: reads the rig's state ("" when none), passes it to `change` and
  // stores what it returns (nothing when it returns the same text). Returns what is stored
  // after. `change` runs with the write lock held: it must not touch the store.
  virtual std::string update_rig_queue(const std::string& rig, const std::function<std::string(const std::string&)>& change,
                                       std::int64_t now_ms) = 0;
};

}  // namespace maglev::server
