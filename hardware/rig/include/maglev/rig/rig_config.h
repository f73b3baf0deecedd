// The rig config file: which physical rigs the server drives, on which serial devices.
//
//   {"rigs": [{"id": "cauca-1", "device": "/dev/ttyACM0", "baud": 115200,
//              "preset": "cauca-lowcost",
//              "calibration": {"gain": 1.2e-7, "offset": 0.0},
//              "slot_s": 600, "gating": false, "description": "bench 3, left"}]}
//
// A bad file is refused whole: every problem is reported with its JSON path (e.g.
// "rigs[1].baud"), the offending value and what is accepted (RigConfigError, with the issue
// type and JSON form of experiment documents' config::ConfigError). docs/rig.md lists the fields.
#pragma once

#include "maglev/config/issues.h"

#include <nlohmann/json.hpp>

#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace maglev::rig {

// gap_m = gain * raw_gap + offset (raw_gap in ADC counts, as the rig's SAMPLE carries it).
struct Calibration {
  double gain = 0.0;     // m per count, finite and non-zero
  double offset = 0.0;   // m, finite
};

struct RigConfig {
  std::string id;                          // 1–16 of [A-Za-z0-9._-]; unique in the file
  std::string device;                      // absolute path of the serial device (or a pty)
  unsigned baud = 115200;                  // one of kBaudRates
  std::string preset;                      // cauca-lowcost, ecp-730 or quanser-maglev
  std::optional<Calibration> calibration;  // when given, overrides the rig's HELLO calibration
  double slot_s = 600.0;                   // length of a queue slot, 1 s … 1 day
  bool gating = false;                     // a session needs a completed run of the same experiment on the twin first
  std::string description;
};

// "rig config refused (2 problems): rigs[0].baud = 1234: must be one of ...; ...".
class RigConfigError : public config::IssueError {
 public:
  explicit RigConfigError(std::vector<config::ConfigIssue> issues)
      : config::IssueError("rig config refused", std::move(issues)) {}
};

// The accepted baud rates.
std::span<const unsigned> baud_rates();

// Parses a whole rig config document. Throws RigConfigError listing every problem.
std::vector<RigConfig> parse_rig_config(const nlohmann::json& document);
// Reads and parses a file; a file that cannot be read or is not JSON is a RigConfigError too
// (path "" with the reason).
std::vector<RigConfig> load_rig_config(const std::string& path);

// The config as JSON (every field explicit), e.g. for the server's rig listing.
nlohmann::json to_json(const RigConfig& config);

}  // namespace maglev::rig
