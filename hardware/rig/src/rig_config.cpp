// The rig config file (rig_config.h).
#include "maglev/rig/rig_config.h"

#include "maglev/config/json_text.h"
#include "maglev/control/nominal_model.h"

#include <algorithm>
#include <array>
#include <map>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

namespace maglev::rig {

namespace {

using nlohmann::json;
using config::ConfigIssue;

constexpr std::array<unsigned, 13> kBaudRates = {9600,   19200,  38400,  57600,  115200,  230400, 460800,
                                                 500000, 576000, 921600, 1000000, 2000000, 3000000};

std::string list_text(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s;
}

std::string baud_text() {
  std::string s;
  for (unsigned b : kBaudRates) s += (s.empty() ? "" : ", ") + std::to_string(b);
  return s;
}

bool id_char(char c) {
  return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' ||
         c == '-';
}

bool valid_id(const std::string& s) {
  return !s.empty() && s.size() <= 16 && std::all_of(s.begin(), s.end(), id_char);
}

class Reader {
 public:
  Reader(const json& object, std::string path, std::vector<ConfigIssue>& issues)
      : obj_(object), path_(std::move(path)), issues_(issues) {}

  std::string child(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  void add(const std::string& path, const json* value, const std::string& message) {
    issues_.push_back({path, value ? value->dump() : std::string(), message});
  }
  const json* get(const std::string& key) {
    seen_.insert(key);
    auto it = obj_.find(key);
    return it == obj_.end() ? nullptr : &*it;
  }
  // Unknown keys are refused, listing the accepted ones.
  void finish(const std::vector<std::string>& accepted) {
    for (auto it = obj_.begin(); it != obj_.end(); ++it) {
      if (!seen_.count(it.key()))
        add(child(it.key()), &it.value(), "unknown field (accepted: " + list_text(accepted) + ")");
    }
  }

 private:
  const json& obj_;
  std::string path_;
  std::vector<ConfigIssue>& issues_;
  std::set<std::string> seen_;
};

RigConfig parse_rig(const json& j, const std::string& path, std::vector<ConfigIssue>& issues) {
  RigConfig c;
  if (!j.is_object()) {
    issues.push_back({path, j.dump(), "must be an object {\"id\", \"device\", \"preset\", ...}"});
    return c;
  }
  Reader r(j, path, issues);
  const std::string id_rule = "a string of 1 to 16 characters among A-Z a-z 0-9 . _ -";
  if (const json* v = r.get("id"); !v) {
    r.add(r.child("id"), nullptr, "is required: " + id_rule);
  } else if (!v->is_string() || !valid_id(v->get<std::string>())) {
    r.add(r.child("id"), v, "must be " + id_rule);
  } else {
    c.id = v->get<std::string>();
  }
  if (const json* v = r.get("device"); !v) {
    r.add(r.child("device"), nullptr, "is required: the absolute path of the serial device, e.g. \"/dev/ttyACM0\"");
  } else if (!v->is_string() || v->get<std::string>().size() < 2 || v->get<std::string>()[0] != '/') {
    r.add(r.child("device"), v, "must be the absolute path of a serial device, e.g. \"/dev/ttyACM0\"");
  } else {
    c.device = v->get<std::string>();
  }
  if (const json* v = r.get("baud")) {
    const bool ok = v->is_number_integer() && v->get<long long>() > 0 &&
                    std::find(kBaudRates.begin(), kBaudRates.end(), v->get<unsigned long long>()) != kBaudRates.end();
    if (!ok) r.add(r.child("baud"), v, "must be one of " + baud_text());
    else c.baud = v->get<unsigned>();
  }
  std::vector<std::string> presets;
  for (const auto& p : control::preset_names()) presets.push_back(p);
  if (const json* v = r.get("preset"); !v) {
    r.add(r.child("preset"), nullptr, "is required: one of " + list_text(presets));
  } else if (!v->is_string() ||
             std::find(presets.begin(), presets.end(), v->get<std::string>()) == presets.end()) {
    r.add(r.child("preset"), v, "must be one of " + list_text(presets));
  } else {
    c.preset = v->get<std::string>();
  }
  if (const json* v = r.get("calibration")) {
    const std::string cp = r.child("calibration");
    if (!v->is_object()) {
      r.add(cp, v, "must be an object {\"gain\": m per count (finite, non-zero), \"offset\": m (finite)}");
    } else {
      Reader cr(*v, cp, issues);
      Calibration cal;
      bool ok = true;
      const json* g = cr.get("gain");
      if (!g) {
        cr.add(cr.child("gain"), nullptr, "is required: m per count, a finite non-zero number");
        ok = false;
      } else if (!g->is_number() || !std::isfinite(g->get<double>()) || g->get<double>() == 0.0) {
        cr.add(cr.child("gain"), g, "must be a finite non-zero number (m per count)");
        ok = false;
      } else {
        cal.gain = g->get<double>();
      }
      const json* o = cr.get("offset");
      if (!o) {
        cr.add(cr.child("offset"), nullptr, "is required: m, a finite number");
        ok = false;
      } else if (!o->is_number() || !std::isfinite(o->get<double>())) {
        cr.add(cr.child("offset"), o, "must be a finite number (m)");
        ok = false;
      } else {
        cal.offset = o->get<double>();
      }
      cr.finish({"gain", "offset"});
      if (ok) c.calibration = cal;
    }
  }
  if (const json* v = r.get("slot_s")) {
    if (!v->is_number() || !std::isfinite(v->get<double>()) || v->get<double>() < 1.0 ||
        v->get<double>() > 86400.0)
      r.add(r.child("slot_s"), v, "must be a number of seconds in [1, 86400]");
    else
      c.slot_s = v->get<double>();
  }
  if (const json* v = r.get("gating")) {
    if (!v->is_boolean()) r.add(r.child("gating"), v, "must be true or false");
    else c.gating = v->get<bool>();
  }
  if (const json* v = r.get("description")) {
    if (!v->is_string()) r.add(r.child("description"), v, "must be a string");
    else c.description = v->get<std::string>();
  }
  r.finish({"id", "device", "baud", "preset", "calibration", "slot_s", "gating", "description"});
  return c;
}

}  // namespace

std::span<const unsigned> baud_rates() { return kBaudRates; }

std::vector<RigConfig> parse_rig_config(const json& document) {
  std::vector<ConfigIssue> issues;
  std::vector<RigConfig> rigs;
  if (!document.is_object()) {
    issues.push_back({"", document.dump(), "must be an object {\"rigs\": [...]}"});
    throw RigConfigError(issues);
  }
  Reader top(document, "", issues);
  const json* list = top.get("rigs");
  if (!list) {
    top.add("rigs", nullptr, "is required: an array of rig objects");
  } else if (!list->is_array()) {
    top.add("rigs", list, "must be an array of rig objects");
  } else {
    std::map<std::string, size_t> ids, devices;
    for (size_t i = 0; i < list->size(); ++i) {
      const std::string path = "rigs[" + std::to_string(i) + "]";
      RigConfig c = parse_rig((*list)[i], path, issues);
      if (!c.id.empty()) {
        auto [it, fresh] = ids.emplace(c.id, i);
        if (!fresh)
          issues.push_back({path + ".id", json(c.id).dump(),
                            "duplicate id: rigs[" + std::to_string(it->second) + "] has it; ids must be unique"});
      }
      if (!c.device.empty()) {
        auto [it, fresh] = devices.emplace(c.device, i);
        if (!fresh)
          issues.push_back({path + ".device", json(c.device).dump(),
                            "duplicate device: rigs[" + std::to_string(it->second) +
                                "] uses it; one rig per device"});
      }
      rigs.push_back(std::move(c));
    }
  }
  top.finish({"rigs"});
  if (!issues.empty()) throw RigConfigError(issues);
  return rigs;
}

std::vector<RigConfig> load_rig_config(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw RigConfigError({{"", "", "cannot read the rig config file " + path}});
  std::stringstream ss;
  ss << in.rdbuf();
  json doc;
  try {
    doc = config::parse_json_text(ss.str());
  } catch (const config::JsonTextError& e) {
    throw RigConfigError({{"", "", "the rig config file " + path + " is not JSON: " + e.what()}});
  }
  return parse_rig_config(doc);
}

json to_json(const RigConfig& c) {
  json j = {{"id", c.id},         {"device", c.device}, {"baud", c.baud},
            {"preset", c.preset}, {"slot_s", c.slot_s}, {"gating", c.gating},
            {"description", c.description}};
  if (c.calibration) j["calibration"] = {{"gain", c.calibration->gain}, {"offset", c.calibration->offset}};
  return j;
}

}  // namespace maglev::rig
