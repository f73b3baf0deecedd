// Grading one submission: its controller is run on the assignment's nominal plant and on every
// hidden plant (sim::run_batch semantics: the same document and seed give the same run), and each
// criterion of the rubric is scored on each plant. docs/grading.md states the semantics.
#pragma once

#include "maglev/grading/assignment.h"

#include <optional>
#include <string>
#include <vector>

namespace maglev::grading {

struct CriterionResult {
  Criterion criterion;
  std::optional<double> value;   // the measured metric; empty when undefined on this run
  bool passed = false;
  double points_earned = 0.0;    // criterion.points when passed, else 0
  std::string reason;            // why it passed or failed, for people
};

struct PlantGrade {
  std::string name;              // "nominal", or the hidden plant's name
  bool hidden = false;
  json plant;                    // the plant part of the expanded document, with the varied values
  json metrics;                  // config::metrics_to_json of the run (null when it failed)
  long contact_events = 0;
  bool ball_lost = false;        // contact_events > assignment.max_contact_events
  std::vector<std::string> reasons;   // the run's outcome: "ball lost: ...", "did not settle ...", errors
  std::vector<CriterionResult> criteria;   // in rubric order
  double points_earned = 0.0;
  bool passed = false;           // every criterion passed
};

struct Grade {
  std::string software_version;  // MAGLEV_VERSION of the build that graded
  std::string assignment;        // the assignment's name
  std::string preset;
  json controller;               // the submitted controller, every parameter explicit
  std::vector<PlantGrade> plants;   // [0] nominal, then the hidden plants in order
  // Each plant is scored out of max_points; the grade is the mean over all plants.
  double points_earned = 0.0;
  double max_points = 0.0;
  int plants_passed = 0;
};

// The version string recorded in every grade.
std::string software_version();

// Takes the controller out of a submission: a controller object ({"type": ...}) or a whole
// experiment document ({"controller": ..., "plant": ...}, whose plant, reference and timing are
// ignored: the assignment fixes them), checks its type is allowed and that it builds on the
// assignment's experiment. Returns the controller object as submitted. Throws GradingError
// (Kind::submission) with paths under "controller" (or "plant.preset" for a document of
// another preset).
json submitted_controller(const Assignment& assignment, const json& submission);

// Runs the controller (as returned by submitted_controller) on plant `plant_index` of the
// assignment and scores it. Never throws for a run that goes wrong: a failed simulation earns 0
// with the error in reasons.
PlantGrade grade_plant(const Assignment& assignment, const json& controller, size_t plant_index);

// Grades on every plant in the calling thread, from the per-plant grades. Throws GradingError
// for a refused submission.
Grade grade(const Assignment& assignment, const json& submission);
Grade assemble_grade(const Assignment& assignment, const json& controller, std::vector<PlantGrade> plants);

// The whole grade, for instructors: every plant with its parameters, seed and variations.
json to_json(const Grade& grade);
// What the student sees: the totals, the nominal plant's breakdown, and for the hidden plants
// only how many there are and how many passed (per criterion too): never their names,
// parameters, seeds, variations, metrics or values.
json student_view(const Grade& grade);

}  // namespace maglev::grading
