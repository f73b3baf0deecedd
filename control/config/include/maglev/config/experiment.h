// Reads an experiment document (../shared/spec/EXPERIMENT.md, docs/experiment.md) into the
// core's objects. A bad document is refused whole: every problem found is reported with its
// JSON path, the offending value and what is accepted, and nothing is built.
#pragma once

#include "maglev/control/controller.h"
#include "maglev/control/metrics.h"
#include "maglev/control/nominal_model.h"
#include "maglev/control/reference.h"
#include "maglev/config/issues.h"
#include "maglev/config/json_text.h"

#include <nlohmann/json.hpp>

#include <map>
#include <memory>
#include <stdexcept>
#include <optional>
#include <string>
#include <vector>

namespace maglev::config {

using nlohmann::json;

// The parsed plant part (the true plant; sim/ builds the simulated rig from it).
struct PlantConfig {
  std::string preset;
  std::unique_ptr<control::NominalModel> model;   // nominal model with plant.parameters applied
  json parameters = json::object();               // overrides as given (sim-only names included)
  std::uint64_t seed = 0;
  control::Vector initial_state;                  // model order
  // plant.variations: relative spreads by parameter name; each parameter p is multiplied by
  // (1 + s·U) with U uniform in [−1, 1] drawn from the seed (parameters in name order), so the
  // same document and seed give the same varied plant. `varied` holds the values drawn.
  json variations = json::object();
  json varied = json::object();
};

struct Experiment {
  json document;                                   // the expanded document: every default explicit
  PlantConfig plant;
  std::unique_ptr<control::NominalModel> controller_model;   // nominal + controller.model
  std::unique_ptr<control::Controller> controller;
  std::unique_ptr<control::Reference> reference;
  double sample_time_s = 0.0;
  double duration_s = 0.0;
  control::MetricsOptions metrics_options;
};

// A plant.parameters name accepted beyond the preset's nominal parameters (the simulated
// rig's non-idealities, e.g. noise_std_m), with its range.
struct ExtraParameter {
  std::string name;
  double min, max;
  std::string description;
};
struct ParseOptions {
  // preset name → extra accepted plant.parameters
  std::map<std::string, std::vector<ExtraParameter>> extra_plant_parameters;
  // The longest run accepted (simulated time), s.
  double max_duration_s = 3600.0;
};

// Accepted sample times, s: 10 µs … 100 ms.
inline constexpr double kMinSampleTime_s = 1e-5;
inline constexpr double kMaxSampleTime_s = 0.1;

// Parses and builds a whole experiment. Throws ConfigError.
Experiment parse_experiment(const json& document, const ParseOptions& options = {});

// The controller part alone, for a preset, sample time and controller model. Fills `expanded`
// with the controller object with every parameter explicit. Throws ConfigError with paths
// under `path` (normally "controller").
std::unique_ptr<control::Controller> parse_controller(const json& controller,
                                                      const control::NominalModel& model,
                                                      double sample_time_s, json* expanded,
                                                      const std::string& path = "controller");

// The reference part alone. `default_offset` fills offset/value fields that are absent
// (the preset's operating gap). `unit_suffix` is "_m" for a gap reference and "" for an
// open-loop command profile. Throws ConfigError with paths under `path`.
std::unique_ptr<control::Reference> parse_reference(const json& reference, double default_offset,
                                                    json* expanded,
                                                    const std::string& path = "reference",
                                                    const std::string& unit_suffix = "_m");

// Where a gap reference leaves the travel [gap_min_m, gap_max_m] at the samples t = k·Ts,
// from_s <= t < to_s: a message naming the first such time and value, or nothing when it stays
// inside (bounds included). A setpoint the ball cannot reach is bad input, refused at its path.
std::optional<std::string> reference_outside_travel(const control::Reference& reference, double from_s,
                                                    double to_s, double sample_time_s, double gap_min_m,
                                                    double gap_max_m);

// The named paper designs of a preset ("from_paper" shortcuts): {type, name, parameters}.
json paper_designs(const std::string& preset);

// Metrics as JSON (NaN as null), with EXPERIMENT.md's names.
json metrics_to_json(const control::Metrics& m);

}  // namespace maglev::config
