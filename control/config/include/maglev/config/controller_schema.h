// The controller parameters of the experiment document as data: for each controller type, every
// parameter with its kind, unit, limits or accepted values, default and whether it is required,
// and the presets the type is valid for. parse_controller() reads every parameter through this
// table (defaults, ranges, accepted strings, vector lengths, presets), so a client that validates
// against controller_schema() refuses exactly the single-field values the server refuses.
// Structural checks across fields (matrix sizes, a proper transfer function, a design with a
// solution) stay in parse_controller().
#pragma once

#include "maglev/control/nominal_model.h"

#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <vector>

namespace maglev::config {

struct ControllerParameter {
  std::string name;
  // "number"; "choice" (one of `choices`); "vector" (`length` numbers, each within the limits);
  // "matrix" (an array of rows of numbers; for Q also `length` diagonal weights); "poles"
  // (`length` poles, each a number or [re, im]); "reference" (an open-loop command profile).
  std::string kind = "number";
  std::string unit;                       // "" when unitless or depending on other fields
  std::optional<double> min, max;         // numbers and vector entries
  bool min_exclusive = false, max_exclusive = false;
  std::vector<std::string> choices;
  std::optional<size_t> length;
  nlohmann::json default_value;           // null: none (required, or absent unless given)
  bool required = false;                  // required (within its `design`, when it has one)
  // The gain design this parameter belongs to ("lqr", "place", "gains"), "" for every design.
  std::string design;
  std::string below;                      // must be below this other parameter (output_min)
  std::string description;
};

struct ControllerType {
  std::string type;
  std::string label;
  std::string description;
  std::vector<std::string> presets;       // the presets it is valid for
  // Alternative ways to get the gain, in the order the parser tries them: "gains" (K given),
  // "place" (poles given), "lqr" (Q and R). Empty for laws without a designed gain.
  std::vector<std::string> designs;
  std::vector<ControllerParameter> parameters;
};

// Every controller type, parameters sized and bounded for `model` (its states, actuator range,
// travel). The order is the order of the document's type list.
std::vector<ControllerType> controller_types(const control::NominalModel& model);
// One type (nullptr for an unknown type; the table lives as long as the returned vector).
const ControllerType* find_controller_type(const std::vector<ControllerType>& types, const std::string& type);

// Parameters that make a working start for `type` on the model's preset where the paper has no
// design for it (checked on the simulated rigs by tests/config); empty when none is known.
// For a type with gain designs, every design's parameters are given.
nlohmann::json suggested_parameters(const std::string& type, const control::NominalModel& model);

// The table as JSON, for GET /api/presets: [{type, label, description, presets, valid, designs,
// parameters: [{name, kind, unit, min, max, min_exclusive, max_exclusive, choices, length,
// default, required, design, below, description}], suggested}], valid telling whether the type is
// valid for the model's preset.
nlohmann::json controller_schema(const control::NominalModel& model);

}  // namespace maglev::config
