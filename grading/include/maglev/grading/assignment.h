// An assignment spec (docs/grading.md): the experiment every submission is run in (preset,
// reference, duration, sample time, initial state), the controller types allowed, the rubric
// (criteria on the metrics of EXPERIMENT.md, each with a bound and points) and the hidden test
// plants (seeded relative variations of the preset's parameters, and noise, as the experiment
// document's plant.variations and plant.parameters give them to the simulated rig).
//
// A bad spec is refused whole with every problem found, each with its JSON path, the offending
// value and what is accepted, in the style of the experiment document's errors.
#pragma once

#include "maglev/config/experiment.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace maglev::grading {

using nlohmann::json;

// A refused assignment spec or submission. what() is one line listing every problem;
// issues() are the problems with their JSON paths (config::ConfigIssue, as for documents).
class GradingError : public config::IssueError {
 public:
  enum class Kind { assignment, submission };
  GradingError(Kind kind, std::vector<config::ConfigIssue> issues)
      : config::IssueError(kind == Kind::assignment ? "assignment spec refused" : "submission refused", std::move(issues)),
        kind_(kind) {}
  Kind kind() const { return kind_; }

 private:
  Kind kind_;
};

// How a measured value is compared with a criterion's bound (the bound itself passes).
enum class Comparison {
  at_most,       // value ≤ bound
  at_least,      // value ≥ bound
  abs_at_most,   // |value| ≤ bound
};
std::string to_string(Comparison c);

struct Criterion {
  std::string metric;       // a metric name of EXPERIMENT.md (config::metrics_to_json's keys)
  Comparison comparison = Comparison::at_most;
  double bound = 0.0;       // in the metric's unit
  double points = 0.0;      // ≥ 0
};

struct HiddenPlant {
  std::string name;           // "hidden-1", ... unless the spec names it
  std::uint64_t seed = 0;     // noise and the draw of the variations
  json parameters = json::object();   // plant.parameters overrides on top of the nominal plant's
  json variations = json::object();   // plant.variations: {"mass_kg": 0.1, ...}
  json varied = json::object();       // the values drawn from the seed (not part of the spec)
};

struct Assignment {
  json spec;                  // the expanded spec: every default explicit
  std::string name;
  std::string preset;
  std::vector<std::string> allowed_controller_types;
  std::vector<Criterion> rubric;
  long max_contact_events = 0;   // more contact events than this on a plant: the ball is lost there
  std::vector<HiddenPlant> hidden_plants;
  // One experiment document per plant, without its controller: [0] the nominal plant, then
  // each hidden plant in order. grade() adds the submitted controller.
  std::vector<json> plant_documents;

  size_t plant_count() const { return plant_documents.size(); }
  double max_points() const;   // Σ points of the rubric: the grade's scale
};

// Every controller type of the core (EXPERIMENT.md), the accepted values of allowed_controller_types.
const std::vector<std::string>& controller_types();
// The metric names a criterion may use: every metric the core computes.
std::vector<std::string> metric_names();

// Parses and validates a spec. Throws GradingError (Kind::assignment).
Assignment parse_assignment(const json& spec);

}  // namespace maglev::grading
