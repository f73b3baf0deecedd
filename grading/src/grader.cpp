// Grading one submission on every plant of an assignment (docs/grading.md).
#include "maglev/grading/grader.h"
#include "maglev/control/version.h"

#include "maglev/sim/batch.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace maglev::grading {

namespace {

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s;
}

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

[[noreturn]] void refuse(std::vector<config::ConfigIssue> issues) {
  throw GradingError(GradingError::Kind::submission, std::move(issues));
}

bool piecewise_constant(const json& reference) {
  const std::string t = reference.value("type", "");
  return t == "constant" || t == "steps" || t == "square" || t == "prbs";
}

// Why a metric has no value on a run that kept the ball.
std::string undefined_reason(const std::string& metric) {
  if (metric == "settling_time_s") return "undefined: did not settle (the gap ends outside the 2 % band)";
  if (metric == "rise_time_s") return "undefined: the gap never reached 90 % of the step";
  if (metric == "overshoot_pct") return "undefined: no step response to measure";
  if (metric == "current_estimate_mae_A") return "undefined: the controller does not estimate the coil current";
  return "undefined on this run";
}

bool compare(Comparison c, double value, double bound) {
  switch (c) {
    case Comparison::at_most: return value <= bound;
    case Comparison::at_least: return value >= bound;
    case Comparison::abs_at_most: return std::abs(value) <= bound;
  }
  return false;
}

std::string comparison_text(const Criterion& c, double value, bool passed) {
  switch (c.comparison) {
    case Comparison::at_most:
      return num(value) + (passed ? " <= " : " > ") + num(c.bound) + (passed ? "" : ": must be at most " + num(c.bound));
    case Comparison::at_least:
      return num(value) + (passed ? " >= " : " < ") + num(c.bound) + (passed ? "" : ": must be at least " + num(c.bound));
    case Comparison::abs_at_most:
      return "|" + num(value) + "|" + (passed ? " <= " : " > ") + num(c.bound) +
             (passed ? "" : ": |value| must be at most " + num(c.bound));
  }
  return {};
}

json criterion_json(const CriterionResult& r) {
  return {{"metric", r.criterion.metric},
          {"comparison", to_string(r.criterion.comparison)},
          {"bound", r.criterion.bound},
          {"points", r.criterion.points},
          {"value", r.value ? json(*r.value) : json(nullptr)},
          {"passed", r.passed},
          {"points_earned", r.points_earned},
          {"reason", r.reason}};
}

json criteria_json(const std::vector<CriterionResult>& criteria) {
  json a = json::array();
  for (const auto& c : criteria) a.push_back(criterion_json(c));
  return a;
}

}  // namespace

std::string software_version() { return maglev::software_version(); }

json submitted_controller(const Assignment& assignment, const json& submission) {
  if (!submission.is_object()) {
    refuse({{"(submission)", submission.dump(),
             "must be a controller object {\"type\": ...} or an experiment document with a \"controller\""}});
  }
  json controller = submission;
  if (submission.contains("controller")) {   // a whole experiment document
    controller = submission["controller"];
    if (submission.contains("plant") && submission["plant"].is_object() && submission["plant"].contains("preset") &&
        submission["plant"]["preset"] != assignment.preset)
      refuse({{"plant.preset", submission["plant"]["preset"].dump(),
               "the assignment is for preset " + assignment.preset}});
  }
  if (!controller.is_object()) refuse({{"controller", controller.dump(), "must be a JSON object {\"type\": ...}"}});
  const auto& allowed = assignment.allowed_controller_types;
  if (!controller.contains("type"))
    refuse({{"controller.type", "", "is required: one of the types this assignment allows (" +
                                        join(allowed) + ")"}});
  const json& type = controller["type"];
  if (!type.is_string() || std::find(allowed.begin(), allowed.end(), type.get<std::string>()) == allowed.end())
    refuse({{"controller.type", type.dump(), "is not allowed by this assignment (allowed: " +
                                                 join(allowed) + ")"}});
  json doc = assignment.plant_documents.at(0);
  doc["controller"] = controller;
  try {
    (void)config::parse_experiment(doc, sim::parse_options());
  } catch (const config::ConfigError& e) {
    refuse(e.issues());
  }
  return controller;
}

PlantGrade grade_plant(const Assignment& assignment, const json& controller, size_t plant_index) {
  PlantGrade g;
  g.hidden = plant_index > 0;
  g.name = g.hidden ? assignment.hidden_plants.at(plant_index - 1).name : "nominal";
  json doc = assignment.plant_documents.at(plant_index);
  doc["controller"] = controller;
  g.plant = doc["plant"];
  g.metrics = nullptr;
  std::string failure;
  try {
    const auto run = sim::run_batch(doc);
    g.plant = run.experiment.document["plant"];
    if (!run.experiment.plant.varied.empty()) g.plant["varied"] = run.experiment.plant.varied;
    g.metrics = config::metrics_to_json(run.metrics);
    g.contact_events = run.metrics.contact_events;
  } catch (const std::exception& e) {
    failure = e.what();
    g.reasons.push_back(std::string("the run failed: ") + e.what());
  }
  if (failure.empty()) {
    g.ball_lost = g.contact_events > assignment.max_contact_events;
    if (g.ball_lost)
      g.reasons.push_back("ball lost: " + std::to_string(g.contact_events) + " contact events with the travel limits (" +
                          (assignment.max_contact_events == 0 ? std::string("none")
                                                              : "at most " + std::to_string(assignment.max_contact_events)) +
                          " tolerated)");
    if (g.metrics["settling_time_s"].is_null() && piecewise_constant(doc.value("reference", json::object())))
      g.reasons.push_back("did not settle within the 2 % band");
  }

  g.passed = !assignment.rubric.empty();
  for (const auto& c : assignment.rubric) {
    CriterionResult r;
    r.criterion = c;
    if (!failure.empty()) {
      r.reason = "not measured: the run failed";
    } else {
      const json& v = g.metrics[c.metric];
      if (v.is_number()) r.value = v.get<double>();
      if (g.ball_lost) {
        r.reason = "ball lost (" + std::to_string(g.contact_events) + " contact events): no points on this plant" +
                   (r.value ? " (measured " + num(*r.value) + ")" : " (the metric is undefined)");
      } else if (!r.value) {
        r.reason = undefined_reason(c.metric);
      } else {
        r.passed = compare(c.comparison, *r.value, c.bound);
        r.reason = comparison_text(c, *r.value, r.passed);
      }
    }
    r.points_earned = r.passed ? c.points : 0.0;
    g.points_earned += r.points_earned;
    g.passed = g.passed && r.passed;
    g.criteria.push_back(std::move(r));
  }
  return g;
}

Grade assemble_grade(const Assignment& assignment, const json& controller, std::vector<PlantGrade> plants) {
  Grade g;
  g.software_version = software_version();
  g.assignment = assignment.name;
  g.preset = assignment.preset;
  g.max_points = assignment.max_points();
  g.plants = std::move(plants);
  // The expanded controller of the nominal run (every parameter explicit), as a stored run keeps it.
  g.controller = controller;
  try {
    json doc = assignment.plant_documents.at(0);
    doc["controller"] = controller;
    g.controller = config::parse_experiment(doc, sim::parse_options()).document["controller"];
  } catch (const std::exception&) {
    // keep the controller as submitted (it was checked by submitted_controller)
  }
  double sum = 0.0;
  for (const auto& p : g.plants) {
    sum += p.points_earned;
    g.plants_passed += p.passed ? 1 : 0;
  }
  g.points_earned = g.plants.empty() ? 0.0 : sum / static_cast<double>(g.plants.size());
  return g;
}

Grade grade(const Assignment& assignment, const json& submission) {
  const json controller = submitted_controller(assignment, submission);
  std::vector<PlantGrade> plants;
  for (size_t p = 0; p < assignment.plant_count(); ++p) plants.push_back(grade_plant(assignment, controller, p));
  return assemble_grade(assignment, controller, std::move(plants));
}

json to_json(const Grade& grade) {
  json plants = json::array();
  for (const auto& p : grade.plants)
    plants.push_back({{"name", p.name},
                      {"hidden", p.hidden},
                      {"plant", p.plant},
                      {"metrics", p.metrics},
                      {"contact_events", p.contact_events},
                      {"ball_lost", p.ball_lost},
                      {"reasons", p.reasons},
                      {"criteria", criteria_json(p.criteria)},
                      {"points_earned", p.points_earned},
                      {"passed", p.passed}});
  return {{"software_version", grade.software_version},
          {"assignment", grade.assignment},
          {"preset", grade.preset},
          {"controller", grade.controller},
          {"points_earned", grade.points_earned},
          {"max_points", grade.max_points},
          {"plants_passed", grade.plants_passed},
          {"plant_count", grade.plants.size()},
          {"plants", plants}};
}

json student_view(const Grade& grade) {
  json nominal = nullptr;
  int hidden = 0, hidden_passed = 0, hidden_lost = 0;
  std::vector<int> passed_on;
  json criteria = json::array();
  for (const auto& p : grade.plants) {
    if (!p.hidden) {
      nominal = {{"metrics", p.metrics},
                 {"contact_events", p.contact_events},
                 {"ball_lost", p.ball_lost},
                 {"reasons", p.reasons},
                 {"criteria", criteria_json(p.criteria)},
                 {"points_earned", p.points_earned},
                 {"passed", p.passed}};
      continue;
    }
    ++hidden;
    hidden_passed += p.passed ? 1 : 0;
    hidden_lost += p.ball_lost ? 1 : 0;
    passed_on.resize(std::max(passed_on.size(), p.criteria.size()), 0);
    for (size_t k = 0; k < p.criteria.size(); ++k) passed_on[k] += p.criteria[k].passed ? 1 : 0;
  }
  if (hidden > 0) {
    // Rubric order; bounds and points are the rubric's, which the student sees anyway.
    const auto& first = std::find_if(grade.plants.begin(), grade.plants.end(), [](const PlantGrade& p) { return p.hidden; });
    for (size_t k = 0; k < first->criteria.size(); ++k) {
      const auto& c = first->criteria[k].criterion;
      criteria.push_back({{"metric", c.metric}, {"comparison", to_string(c.comparison)}, {"bound", c.bound},
                          {"points", c.points}, {"passed_on", passed_on[k]}});
    }
  }
  std::string summary = "passed on " + std::to_string(hidden_passed) + " of " + std::to_string(hidden) + " hidden plants";
  if (hidden_lost > 0) summary += "; ball lost on " + std::to_string(hidden_lost);
  return {{"software_version", grade.software_version},
          {"assignment", grade.assignment},
          {"preset", grade.preset},
          {"controller", grade.controller},
          {"points_earned", grade.points_earned},
          {"max_points", grade.max_points},
          {"nominal", nominal},
          {"hidden_plants", {{"count", hidden},
                             {"passed", hidden_passed},
                             {"ball_lost", hidden_lost},
                             {"criteria", criteria},
                             {"summary", summary}}}};
}

}  // namespace maglev::grading
