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
// a message naming both. 1: the hello only; 2: sessions run on the station (start, change,
// stop; started, changed, chunk, ended, acknowledged from the station's spool).
inline constexpr int kStationProtocol = 2;
// The separator of a station's rig's id on the server: "cauca-1@etse-101" (rig@station). It is
// in neither a rig's id (A-Z a-z 0-9 . _ -) nor a station's name (a-z 0-9 -), and the router
// does not split a path segment on it.
inline constexpr char kStationRigSeparator = '@';
// Bounds of what a station sends (a chunk's rows and columns, a text's bytes).
inline constexpr long kMaxChunkSamples = 1000;   // 1000 x 64 columns in base64 fits in 1 MiB
inline constexpr long kMaxChunkColumns = 64;
inline constexpr std::size_t kMaxStationMessageBytes = 1 << 20;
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
// `retry`: the refusal is for now (another lab server holds the station's link, the database
// is unreachable): the station tries again; without it the station gives up (revoked, another
// protocol).
std::string station_refusal_text(const std::string& error, bool retry = false);

// A message of a station after its hello, parsed and bounded (parse_station_message throws
// std::invalid_argument naming the field). Those about a run carry `seq`, the station's spool
// number that the server acknowledges (ack) once what it says is stored.
struct StationMessage {
  enum class Type { rigs, started, changed, change_refused, chunk, ended };
  Type type = Type::rigs;
  std::int64_t seq = 0;
  std::int64_t run = 0;
  nlohmann::json rigs;                  // rigs: [{id, preset, state, reason, firmware, sample_time_s, command_min, command_max}]
  std::int64_t change_seq = 0;          // changed, change_refused: the server's number of the change
  std::int64_t sample = 0;              // started, changed: where; ended: the samples the run took
  nlohmann::json change;                // changed: as the station applied it
  std::string text;                     // change_refused: error; ended: reason
  std::string outcome;                  // ended: completed | stopped | fault
  nlohmann::json metrics;               // ended: object or null
  std::int64_t first = 0, count = 0, columns = 0;   // chunk
  std::vector<unsigned char> data;      // chunk: count * columns float64, row-major, little-endian
};
StationMessage parse_station_message(const std::string& text);
const char* to_string(StationMessage::Type type);

// What the server sends a station (its messages are parsed by the station runner).
std::string station_start_text(std::int64_t run, const std::string& session, const std::string& rig,
                               const nlohmann::json& document);
std::string station_change_text(std::int64_t run, std::int64_t change_seq, const nlohmann::json& change);
std::string station_stop_text(std::int64_t run, const std::string& reason);
std::string station_ack_text(std::int64_t seq);

// Base64 (the standard alphabet, padded) of a chunk's bytes, and back (nullopt when it is not).
std::string to_base64(const std::vector<unsigned char>& bytes);
std::optional<std::vector<unsigned char>> from_base64(const std::string& text, std::size_t max_bytes);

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
