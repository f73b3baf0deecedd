// The station link's messages and the registry of connected stations (station_link.h).
#include "maglev/server/station_link.h"

#include "maglev/config/json_text.h"

namespace maglev::server {

using nlohmann::json;

namespace {

std::string text_field(const json& j, const char* key, std::size_t max) {
  if (!j.contains(key) || !j[key].is_string()) throw std::invalid_argument(std::string(key) + ": must be a text");
  const auto& s = j[key].get_ref<const std::string&>();
  if (s.empty() || s.size() > max || !config::valid_utf8(s))
    throw std::invalid_argument(std::string(key) + ": must be 1 to " + std::to_string(max) + " bytes of UTF-8");
  return s;
}

}  // namespace

StationHello parse_station_hello(const std::string& text) {
  const json j = json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw std::invalid_argument("the hello is not a JSON object");
  if (!j.contains("type") || !j["type"].is_string() || j["type"] != "hello")
    throw std::invalid_argument("type: the first message must be a hello");
  StationHello h;
  if (!j.contains("protocol") || !j["protocol"].is_number_integer()) throw std::invalid_argument("protocol: must be an integer");
  const auto p = j["protocol"].get<std::int64_t>();
  if (p < 0 || p > 1'000'000) throw std::invalid_argument("protocol: out of range");
  h.protocol = static_cast<int>(p);
  h.software = text_field(j, "software", 40);
  if (j.contains("rigs")) {
    if (!j["rigs"].is_array() || j["rigs"].size() > 64) throw std::invalid_argument("rigs: must be a list of at most 64 rigs");
    for (std::size_t i = 0; i < j["rigs"].size(); ++i) {
      const json& r = j["rigs"][i];
      const std::string at = "rigs[" + std::to_string(i) + "].";
      if (!r.is_object()) throw std::invalid_argument(at + ": must be an object");
      try {
        h.rigs.push_back({{"id", text_field(r, "id", 64)}, {"preset", text_field(r, "preset", 64)}});
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument(at + e.what());
      }
    }
  }
  return h;
}

std::string station_hello_text(const StationHello& h) {
  return json{{"type", "hello"}, {"protocol", h.protocol}, {"software", h.software}, {"rigs", h.rigs}}.dump();
}

std::string station_welcome_text(const std::string& software) {
  return json{{"type", "welcome"}, {"protocol", kStationProtocol}, {"software", software}}.dump();
}

std::string station_refusal_text(const std::string& error) {
  return json{{"type", "refused"}, {"error", error}}.dump();
}

std::uint64_t StationRegistry::connected(std::int64_t id, StationHello hello, std::int64_t now_ms, Closer close) {
  Closer previous;
  std::uint64_t serial = 0;
  {
    std::lock_guard lock(mutex_);
    serial = next_serial_++;
    auto it = links_.find(id);
    if (it != links_.end()) previous = std::move(it->second.close);
    links_[id] = Link{std::move(hello), now_ms, std::nullopt, serial, std::move(close)};
  }
  if (previous) previous("the station connected again: this link is replaced");
  return serial;
}

void StationRegistry::close(std::int64_t id, const std::string& why) {
  Closer c;
  {
    std::lock_guard lock(mutex_);
    auto it = links_.find(id);
    if (it == links_.end()) return;
    c = it->second.close;
  }
  if (c) c(why);
}

void StationRegistry::disconnected(std::int64_t id, std::uint64_t serial, const std::string& reason, std::int64_t now_ms) {
  std::lock_guard lock(mutex_);
  auto it = links_.find(id);
  if (it == links_.end() || it->second.serial != serial) return;   // a newer link replaced it
  links_.erase(it);
  gone_[id] = {reason, now_ms};
}

void StationRegistry::round_trip(std::int64_t id, std::uint64_t serial, double ms) {
  std::lock_guard lock(mutex_);
  auto it = links_.find(id);
  if (it != links_.end() && it->second.serial == serial) it->second.rtt_ms = ms;
}

std::optional<StationRegistry::Link> StationRegistry::link(std::int64_t id) const {
  std::lock_guard lock(mutex_);
  auto it = links_.find(id);
  if (it == links_.end()) return std::nullopt;
  return it->second;
}

std::pair<std::string, std::int64_t> StationRegistry::last_disconnect(std::int64_t id) const {
  std::lock_guard lock(mutex_);
  auto it = gone_.find(id);
  return it == gone_.end() ? std::pair<std::string, std::int64_t>{"", 0} : it->second;
}

}  // namespace maglev::server
