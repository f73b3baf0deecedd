// The station link's messages and the registry of connected stations (station_link.h).
#include "maglev/server/station_link.h"

#include "maglev/config/json_text.h"

#include <sodium.h>

#include <cctype>
#include <cmath>
#include <cstring>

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

std::int64_t int_field(const json& j, const char* key, std::int64_t lo, std::int64_t hi) {
  if (!j.contains(key) || !j[key].is_number_integer())
    throw std::invalid_argument(std::string(key) + ": must be an integer");
  const auto v = j[key].get<std::int64_t>();
  if (v < lo || v > hi)
    throw std::invalid_argument(std::string(key) + ": " + std::to_string(v) + " is not in " + std::to_string(lo) + ".." +
                                std::to_string(hi));
  return v;
}

std::string any_text(const json& j, const char* key, std::size_t max) {
  if (!j.contains(key)) return "";
  if (!j[key].is_string()) throw std::invalid_argument(std::string(key) + ": must be a text");
  const auto& s = j[key].get_ref<const std::string&>();
  if (s.size() > max || !config::valid_utf8(s))
    throw std::invalid_argument(std::string(key) + ": must be at most " + std::to_string(max) + " bytes of UTF-8");
  return s;
}

constexpr std::int64_t kMaxId = std::int64_t{1} << 53;

// A station's text as JSON, with the HTTP side's limits (nesting depth, UTF-8, number range):
// a deep [[[[... must not exhaust a network thread's stack in a later copy or dump.
json parse_bounded(const std::string& text, const char* what) {
  try {
    return config::parse_json_text(text);
  } catch (const config::JsonTextError& e) {
    throw std::invalid_argument(std::string(what) + " is not JSON the server reads: " + config::excerpt(e.what(), 200));
  }
}

// A rig's id as a rig file allows it: 1 to 16 of A-Z a-z 0-9 . _ -
std::string rig_id_field(const json& r) {
  const std::string id = text_field(r, "id", 16);
  for (char c : id)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '.' && c != '_' && c != '-')
      throw std::invalid_argument("id: must be 1 to 16 of A-Z a-z 0-9 . _ -");
  return id;
}

}  // namespace

const char* to_string(StationMessage::Type t) {
  switch (t) {
    case StationMessage::Type::rigs: return "rigs";
    case StationMessage::Type::started: return "started";
    case StationMessage::Type::changed: return "changed";
    case StationMessage::Type::change_refused: return "change_refused";
    case StationMessage::Type::chunk: return "chunk";
    case StationMessage::Type::ended: return "ended";
  }
  return "?";
}

StationMessage parse_station_message(const std::string& text) {
  if (text.size() > kMaxStationMessageBytes) throw std::invalid_argument("the message is longer than 1 MiB");
  const json j = parse_bounded(text, "the message");
  if (!j.is_object()) throw std::invalid_argument("the message is not a JSON object");
  const std::string type = any_text(j, "type", 40);
  StationMessage m;
  if (type == "rigs") {
    m.type = StationMessage::Type::rigs;
    if (!j.contains("rigs") || !j["rigs"].is_array() || j["rigs"].size() > 64)
      throw std::invalid_argument("rigs: must be a list of at most 64 rigs");
    m.rigs = json::array();
    for (std::size_t i = 0; i < j["rigs"].size(); ++i) {
      const json& r = j["rigs"][i];
      const std::string at = "rigs[" + std::to_string(i) + "].";
      if (!r.is_object()) throw std::invalid_argument(at + ": must be an object");
      try {
        json out = {{"id", rig_id_field(r)},
                    {"preset", text_field(r, "preset", 64)},
                    {"state", text_field(r, "state", 20)},
                    {"reason", any_text(r, "reason", 400)},
                    {"firmware", any_text(r, "firmware", 40)}};
        if (out["state"] != "online" && out["state"] != "offline" && out["state"] != "busy")
          throw std::invalid_argument("state: must be online, offline or busy");
        for (const char* k : {"sample_time_s", "command_min", "command_max"}) {
          if (!r.contains(k) || r[k].is_null()) {
            out[k] = nullptr;
          } else if (!r[k].is_number() || !std::isfinite(r[k].get<double>())) {
            throw std::invalid_argument(std::string(k) + ": must be a finite number or null");
          } else {
            out[k] = r[k].get<double>();
          }
        }
        if (r.contains("gating") && !r["gating"].is_boolean()) throw std::invalid_argument("gating: must be true or false");
        out["gating"] = r.value("gating", false);
        m.rigs.push_back(std::move(out));
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument(at + e.what());
      }
    }
    return m;
  }
  m.seq = int_field(j, "seq", 1, kMaxId);
  m.run = int_field(j, "run", 1, kMaxId);
  if (type == "started") {
    m.type = StationMessage::Type::started;
    m.sample = int_field(j, "sample", 0, kMaxId);
  } else if (type == "changed") {
    m.type = StationMessage::Type::changed;
    m.change_seq = int_field(j, "change_seq", 1, kMaxId);
    m.sample = int_field(j, "sample", 0, kMaxId);
    if (!j.contains("change") || !j["change"].is_object()) throw std::invalid_argument("change: must be an object");
    m.change = j["change"];
    const std::string kind = m.change.value("kind", "");
    if ((kind != "reference" && kind != "controller") || !m.change.contains(kind) || !m.change[kind].is_object())
      throw std::invalid_argument("change: must be {\"kind\": \"reference\"|\"controller\", <kind>: {...}}");
  } else if (type == "change_refused") {
    m.type = StationMessage::Type::change_refused;
    m.change_seq = int_field(j, "change_seq", 1, kMaxId);
    m.text = any_text(j, "error", 1000);
  } else if (type == "chunk") {
    m.type = StationMessage::Type::chunk;
    m.first = int_field(j, "first", 0, kMaxId);
    m.count = int_field(j, "count", 1, kMaxChunkSamples);
    m.columns = int_field(j, "columns", 1, kMaxChunkColumns);
    const auto bytes = static_cast<std::size_t>(m.count * m.columns * 8);
    auto data = from_base64(any_text(j, "data", kMaxStationMessageBytes), bytes);
    if (!data || data->size() != bytes)
      throw std::invalid_argument("data: must be base64 of count x columns float64 values (" + std::to_string(bytes) +
                                  " bytes)");
    m.data = std::move(*data);
  } else if (type == "ended") {
    m.type = StationMessage::Type::ended;
    m.outcome = any_text(j, "outcome", 20);
    if (m.outcome != "completed" && m.outcome != "stopped" && m.outcome != "fault")
      throw std::invalid_argument("outcome: must be completed, stopped or fault");
    m.text = any_text(j, "reason", 1000);
    m.sample = int_field(j, "samples", 0, kMaxId);
    m.metrics = j.contains("metrics") ? j["metrics"] : json(nullptr);
    if (!m.metrics.is_null() && !m.metrics.is_object()) throw std::invalid_argument("metrics: must be an object or null");
    if (m.metrics.is_object())
      for (auto it = m.metrics.begin(); it != m.metrics.end(); ++it)
        if (it.key().size() > 64 || !(it->is_number() || it->is_null()))
          throw std::invalid_argument("metrics." + config::excerpt(it.key(), 64) + ": must be a number or null");
  } else {
    throw std::invalid_argument("type: " + config::excerpt(type, 40) +
                                " is not one of rigs, started, changed, change_refused, chunk, ended");
  }
  return m;
}

std::string station_start_text(std::int64_t run, const std::string& session, const std::string& rig, const json& document) {
  return json{{"type", "start"}, {"run", run}, {"session", session}, {"rig", rig}, {"document", document}}.dump();
}

std::string station_change_text(std::int64_t run, std::int64_t change_seq, const json& change) {
  return json{{"type", "change"}, {"run", run}, {"change_seq", change_seq}, {"change", change}}.dump();
}

std::string station_stop_text(std::int64_t run, const std::string& reason) {
  return json{{"type", "stop"}, {"run", run}, {"reason", reason}}.dump();
}

std::string station_ack_text(std::int64_t seq) { return json{{"type", "ack"}, {"seq", seq}}.dump(); }

std::string to_base64(const std::vector<unsigned char>& bytes) {
  std::string out(sodium_base64_ENCODED_LEN(bytes.size(), sodium_base64_VARIANT_ORIGINAL), '\0');
  sodium_bin2base64(out.data(), out.size(), bytes.data(), bytes.size(), sodium_base64_VARIANT_ORIGINAL);
  out.resize(std::strlen(out.c_str()));
  return out;
}

std::optional<std::vector<unsigned char>> from_base64(const std::string& text, std::size_t max_bytes) {
  if (text.size() / 4 * 3 > max_bytes + 3) return std::nullopt;
  std::vector<unsigned char> out(text.size() / 4 * 3 + 3);
  std::size_t n = 0;
  if (sodium_base642bin(out.data(), out.size(), text.data(), text.size(), nullptr, &n, nullptr,
                        sodium_base64_VARIANT_ORIGINAL) != 0)
    return std::nullopt;
  out.resize(n);
  return out;
}

StationHello parse_station_hello(const std::string& text) {
  if (text.size() > kMaxStationMessageBytes) throw std::invalid_argument("the hello is longer than 1 MiB");
  const json j = parse_bounded(text, "the hello");
  if (!j.is_object()) throw std::invalid_argument("the hello is not a JSON object");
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
        h.rigs.push_back({{"id", rig_id_field(r)}, {"preset", text_field(r, "preset", 64)}});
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

std::string station_refusal_text(const std::string& error, bool retry) {
  json j = {{"type", "refused"}, {"error", error}};
  if (retry) j["retry"] = true;
  return j.dump();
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
