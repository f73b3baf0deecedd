// The link of a rig station to the lab server (docs/rig-station.md): its protocol version, the
// hello a station opens the link with, and the registry of the stations connected now (state,
// versions, the link's round-trip time) that the admin page shows. The WebSocket itself is
// server.cpp's StationSocket on the server and rig_station_command.cpp on the station.
#pragma once

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace maglev::server {

// The version of the station <-> server messages. A station of another version is refused with
// a message naming both.
inline constexpr int kStationProtocol = 1;
inline constexpr const char* kStationLinkPath = "/api/stations/link";

// {"type": "hello", "protocol": 1, "software": "0.1.0", "rigs": [{"id", "preset"}, ...]}
struct StationHello {
  int protocol = 0;
  std::string software;
  nlohmann::json rigs = nlohmann::json::array();   // [{id, preset}], at most 64
};
// Throws std::invalid_argument naming the field that is wrong.
StationHello parse_station_hello(const std::string& text);
// The station's hello, as the station sends it.
std::string station_hello_text(const StationHello& hello);
// What the server answers: welcome, or the refusal that names why (a station of another protocol).
std::string station_welcome_text(const std::string& software);
std::string station_refusal_text(const std::string& error);

// The stations connected now. Thread-safe.
class StationRegistry {
 public:
  // Ends a link (from any thread), telling the station why.
  using Closer = std::function<void(const std::string& why)>;
  struct Link {
    StationHello hello;
    std::int64_t connected_at_ms = 0;
    std::optional<double> rtt_ms;   // the last ping's round trip
    std::uint64_t serial = 0;       // which connection (a reconnect replaces the old one)
    Closer close;
  };
  // A new link of the station; returns its serial (the link's own, for disconnected()). The
  // station's previous link, if any, is closed: one link per station.
  std::uint64_t connected(std::int64_t station_id, StationHello hello, std::int64_t now_ms, Closer close);
  // Closes the station's link, if it has one (it was revoked).
  void close(std::int64_t station_id, const std::string& why);
  // The link of that serial is gone (a newer one of the same station stays).
  void disconnected(std::int64_t station_id, std::uint64_t serial, const std::string& reason, std::int64_t now_ms);
  void round_trip(std::int64_t station_id, std::uint64_t serial, double ms);
  std::optional<Link> link(std::int64_t station_id) const;
  // Why the station's last link ended and when ("" and 0: none ended since the server started).
  std::pair<std::string, std::int64_t> last_disconnect(std::int64_t station_id) const;

 private:
  mutable std::mutex mutex_;
  std::uint64_t next_serial_ = 1;
  std::map<std::int64_t, Link> links_;
  std::map<std::int64_t, std::pair<std::string, std::int64_t>> gone_;
};

}  // namespace maglev::server
