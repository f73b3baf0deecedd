// Reading experiment documents: the papers' designs expand, every reference type parses, and
// every kind of bad document is refused whole with the JSON path, the value and what is accepted.
#include "maglev/config/experiment.h"
#include "maglev/control/feedback_linearization.h"
#include "maglev/control/lqr_integral_observer.h"
#include "maglev/control/pid_controller.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

using maglev::config::ConfigError;
using maglev::config::json;
using maglev::config::parse_experiment;

namespace {

json base() {
  return json::parse(R"({
    "plant": {"preset": "cauca-lowcost", "initial_state": {"gap_m": 0.008, "velocity_m_per_s": 0, "coil_current_A": 0}},
    "controller": {"type": "pd", "from_paper": "table-4"},
    "reference": {"type": "constant", "value_m": 0.005},
    "sample_time_s": 0.001,
    "duration_s": 3
  })");
}

// Parses `doc`, expecting refusal; returns the issues.
std::vector<maglev::config::ConfigIssue> refused(const json& doc) {
  try {
    parse_experiment(doc);
  } catch (const ConfigError& e) {
    EXPECT_FALSE(e.issues().empty());
    return e.issues();
  }
  ADD_FAILURE() << "document accepted: " << doc.dump();
  return {};
}

// The one issue at `path` (fails the test when absent).
maglev::config::ConfigIssue issue_at(const std::vector<maglev::config::ConfigIssue>& issues, const std::string& path) {
  for (const auto& i : issues)
    if (i.path == path) return i;
  std::string all;
  for (const auto& i : issues) all += i.path + ": " + i.message + "\n";
  ADD_FAILURE() << "no issue at " << path << "; issues:\n" << all;
  return {};
}

}  // namespace

TEST(ExperimentConfig, PaperTable4ExpandsToExplicitParameters) {
  auto ex = parse_experiment(base());
  ASSERT_TRUE(ex.controller);
  EXPECT_EQ(ex.controller->type(), "pd");
  const auto& p = dynamic_cast<maglev::control::PidController&>(*ex.controller).params();
  EXPECT_DOUBLE_EQ(p.Kp, -0.643);
  EXPECT_DOUBLE_EQ(p.Td_s, 0.079);
  EXPECT_DOUBLE_EQ(p.offset, 0.295);
  EXPECT_DOUBLE_EQ(p.error_scale, 100.0);
  const json& c = ex.document["controller"];
  EXPECT_EQ(c["from_paper"], "table-4");
  EXPECT_EQ(c["parameters"]["error_unit"], "cm");
  EXPECT_EQ(c["parameters"]["derivative_filter_s"], 0.0);
  EXPECT_EQ(c["parameters"]["output_max"], 1.0);
  // The expanded document is itself a valid document that expands to itself.
  json again = ex.document;
  again["controller"].erase("from_paper");
  EXPECT_EQ(parse_experiment(again).document["controller"]["parameters"], c["parameters"]);
}

TEST(ExperimentConfig, GivenParametersOverrideThePaperDesign) {
  json doc = base();
  doc["controller"]["parameters"] = {{"derivative_filter_s", 0.001}};
  auto ex = parse_experiment(doc);
  const auto& p = dynamic_cast<maglev::control::PidController&>(*ex.controller).params();
  EXPECT_DOUBLE_EQ(p.derivative_filter_s, 0.001);
  EXPECT_DOUBLE_EQ(p.Kp, -0.643);
}

TEST(ExperimentConfig, EveryPaperDesignBuilds) {
  for (const std::string preset : {"cauca-lowcost", "ecp-730", "quanser-maglev"}) {
    for (const auto& d : maglev::config::paper_designs(preset)) {
      json doc = base();
      doc["plant"] = {{"preset", preset}};
      doc["controller"] = {{"type", d["type"]}, {"from_paper", d["name"]}};
      EXPECT_NO_THROW(parse_experiment(doc)) << preset << " " << d["name"];
    }
  }
}

TEST(ExperimentConfig, ControllerModelIsKeptApartFromThePlant) {
  json doc = base();
  doc["plant"] = {{"preset", "quanser-maglev"}, {"parameters", {{"Km_N_m2_A2", 9.35e-5}}}};
  doc["controller"] = {{"type", "lqr-integral-observer"}, {"from_paper", "cori"}};
  doc["reference"] = {{"type", "constant"}, {"value_m", 0.009}};
  auto ex = parse_experiment(doc);
  EXPECT_DOUBLE_EQ(ex.plant.model->get("Km_N_m2_A2"), 9.35e-5);     // the true plant
  EXPECT_DOUBLE_EQ(ex.controller_model->get("Km_N_m2_A2"), 8.5e-5);  // what the controller knows
  doc["controller"]["model"] = {{"Km_N_m2_A2", 9.35e-5}};
  auto ex2 = parse_experiment(doc);
  EXPECT_DOUBLE_EQ(ex2.controller_model->get("Km_N_m2_A2"), 9.35e-5);
  EXPECT_NE(dynamic_cast<maglev::control::LqrIntegralObserverController&>(*ex2.controller).design().u_eq,
            dynamic_cast<maglev::control::LqrIntegralObserverController&>(*ex.controller).design().u_eq);
}

TEST(ExperimentConfig, DefaultsAreMadeExplicit) {
  json doc = base();
  doc.erase("sample_time_s");
  doc["plant"].erase("initial_state");
  doc["reference"] = {{"type", "sine"}, {"amplitude_m", 0.001}, {"period_s", 2}};
  auto ex = parse_experiment(doc);
  EXPECT_EQ(ex.document["sample_time_s"], 0.001);
  EXPECT_EQ(ex.document["reference"]["offset_m"], 0.005);   // the preset's operating gap
  EXPECT_EQ(ex.document["reference"]["phase_rad"], 0.0);
  EXPECT_EQ(ex.document["plant"]["initial_state"]["gap_m"], 0.008);   // resting on the floor
  EXPECT_EQ(ex.document["plant"]["seed"], 0);
}

TEST(ExperimentConfig, EveryReferenceTypeParses) {
  const char* refs[] = {
      R"({"type": "constant", "value_m": 0.005})",
      R"({"type": "steps", "initial_m": 0.004, "steps": [{"time_s": 5, "value_m": 0.005}, {"time_s": 15, "value_m": 0.003}]})",
      R"({"type": "sine", "offset_m": 0.005, "amplitude_m": 0.001, "period_s": 40})",
      R"({"type": "square", "offset_m": 0.005, "amplitude_m": 0.0005, "period_s": 2, "duty": 0.5})",
      R"({"type": "trapezoid", "offset_m": 0.003, "amplitude_m": 0.002, "start_s": 1, "rise_s": 2, "hold_s": 3, "fall_s": 2})",
      R"({"type": "ramp", "offset_m": 0.005, "slope_m_per_s": 0.0001, "start_s": 1, "end_s": 5})",
      R"({"type": "chirp", "offset_m": 0.005, "amplitude_m": 0.0002, "f0_Hz": 0.1, "f1_Hz": 5, "duration_s": 20, "method": "logarithmic"})",
      R"({"type": "prbs", "offset_m": 0.005, "amplitude_m": 0.0002, "bit_period_s": 0.05, "order": 7, "seed": 3})"};
  for (const char* r : refs) {
    json doc = base();
    doc["reference"] = json::parse(r);
    auto ex = parse_experiment(doc);
    EXPECT_EQ(ex.reference->type(), doc["reference"]["type"]);
  }
  json doc = base();
  doc["reference"] = json::parse(refs[1]);
  auto ex = parse_experiment(doc);
  EXPECT_DOUBLE_EQ(ex.reference->value(4.999), 0.004);
  EXPECT_DOUBLE_EQ(ex.reference->value(5.0), 0.005);
}

// A setpoint the ball cannot reach is refused at "reference", with the first time and value
// outside the preset's travel (cauca-lowcost: 1 to 8 mm); the bounds themselves are accepted.
TEST(ExperimentConfig, ReferenceOutsideTheTravelIsRefused) {
  const std::pair<const char*, const char*> cases[] = {
      {R"({"type": "constant", "value_m": -1})", "reaches -1 m at t = 0 s"},
      {R"({"type": "steps", "initial_m": 0.005, "steps": [{"time_s": 0.5, "value_m": 0.009}]})", "reaches 0.009 m at t = 0.5 s"},
      {R"({"type": "ramp", "offset_m": 0.005, "slope_m_per_s": 0.01})", "at t = 0.301 s"},
      {R"({"type": "sine", "offset_m": 0.005, "amplitude_m": 0.004, "period_s": 0.8})", "outside the travel [0.001, 0.008] m"},
  };
  for (const auto& [r, want] : cases) {
    json doc = base();
    doc["reference"] = json::parse(r);
    doc["duration_s"] = 1;
    try {
      parse_experiment(doc);
      ADD_FAILURE() << "accepted " << r;
    } catch (const ConfigError& e) {
      ASSERT_EQ(e.issues().size(), 1u) << e.what();
      EXPECT_EQ(e.issues()[0].path, "reference") << e.what();
      EXPECT_NE(std::string(e.what()).find(want), std::string::npos) << e.what();
    }
  }
  json doc = base();
  doc["duration_s"] = 1;
  doc["reference"] = json::parse(R"({"type": "steps", "initial_m": 0.001, "steps": [{"time_s": 0.5, "value_m": 0.008}]})");
  EXPECT_NO_THROW(parse_experiment(doc));
  // A ramp that would leave only after the run ends is accepted.
  doc["reference"] = json::parse(R"({"type": "ramp", "offset_m": 0.005, "slope_m_per_s": 0.002})");
  EXPECT_NO_THROW(parse_experiment(doc));
}

TEST(ExperimentConfig, EveryControllerTypeParses) {
  const std::pair<const char*, const char*> cases[] = {
      {"cauca-lowcost", R"({"type": "pid", "parameters": {"Kp": -0.6, "Ti_s": 2, "Td_s": 0.08, "offset": 0.29, "error_unit": "cm", "anti_windup": "back-calculation"}})"},
      {"ecp-730", R"({"type": "fl-switched", "parameters": {"e_band_m": 0.0005}})"},
      {"quanser-maglev", R"({"type": "state-feedback", "parameters": {"K": [-300, 20, -5], "reference_form": "error"}})"},
      {"quanser-maglev", R"({"type": "lqr-integral-observer", "parameters": {"Q": [[100,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1000]], "R": 1, "observer_poles": [-150, -170]}})"},
      {"cauca-lowcost", R"({"type": "transfer-function", "parameters": {"num": [-0.0508, -0.643], "den": [0.001, 1], "offset": 0.295, "error_unit": "cm"}})"},
      {"cauca-lowcost", R"({"type": "transfer-function", "parameters": {"num": [1, -0.9], "den": [1, -0.5], "domain": "discrete"}})"},
      {"cauca-lowcost", R"({"type": "state-space", "parameters": {"A": [[-10]], "B": [[1, -1]], "C": [[5]], "D": [[0, 0]], "input": "reference-and-measurement", "discretization": "zoh"}})"},
      {"cauca-lowcost", R"({"type": "open-loop", "parameters": {"profile": {"type": "steps", "initial": 0.1, "steps": [{"time_s": 1, "value": 0.3}]}}})"},
  };
  for (const auto& [preset, c] : cases) {
    json doc = base();
    doc["plant"] = {{"preset", preset}};
    doc["controller"] = json::parse(c);
    auto ex = parse_experiment(doc);
    EXPECT_EQ(ex.controller->type(), doc["controller"]["type"]) << c;
  }
}

// ---- refusals ------------------------------------------------------------------------------

TEST(ExperimentConfigRefuses, UnknownControllerType) {
  json doc = base();
  doc["controller"] = {{"type", "fuzzy"}};
  const auto i = issue_at(refused(doc), "controller.type");
  EXPECT_EQ(i.value, "\"fuzzy\"");
  EXPECT_NE(i.message.find("lqr-integral-observer"), std::string::npos) << i.message;
}

TEST(ExperimentConfigRefuses, UnknownReferenceTypeAndPreset) {
  json doc = base();
  doc["reference"]["type"] = "sawtooth";
  doc["plant"]["preset"] = "levitron";
  const auto issues = refused(doc);
  EXPECT_NE(issue_at(issues, "reference.type").message.find("prbs"), std::string::npos);
  EXPECT_NE(issue_at(issues, "plant.preset").message.find("quanser-maglev"), std::string::npos);
}

TEST(ExperimentConfigRefuses, MissingFields) {
  json doc = base();
  doc.erase("duration_s");
  doc["controller"] = {{"type", "pd"}, {"parameters", {{"Td_s", 0.08}}}};   // no Kp
  doc["reference"] = {{"type", "sine"}, {"offset_m", 0.005}};               // no amplitude, period
  const auto issues = refused(doc);
  EXPECT_NE(issue_at(issues, "duration_s").message.find("required"), std::string::npos);
  issue_at(issues, "controller.parameters.Kp");
  issue_at(issues, "reference.amplitude_m");
  issue_at(issues, "reference.period_s");
}

TEST(ExperimentConfigRefuses, ExtraFields) {
  json doc = base();
  doc["colour"] = "blue";
  doc["controller"]["parameters"] = {{"Ti_s", 1.0}};   // a pd has no integral time
  doc["reference"]["value_cm"] = 0.5;
  const auto issues = refused(doc);
  EXPECT_NE(issue_at(issues, "colour").message.find("unknown field"), std::string::npos);
  issue_at(issues, "controller.parameters.Ti_s");
  const auto r = issue_at(issues, "reference.value_cm");
  EXPECT_NE(r.message.find("value_m"), std::string::npos) << r.message;   // says what is accepted
}

TEST(ExperimentConfigRefuses, WrongTypes) {
  json doc = base();
  doc["duration_s"] = "3";
  doc["controller"]["parameters"] = {{"Kp", "fast"}};
  doc["plant"]["parameters"] = {{"mass_kg", true}};
  const auto issues = refused(doc);
  EXPECT_EQ(issue_at(issues, "duration_s").value, "\"3\"");
  EXPECT_EQ(issue_at(issues, "controller.parameters.Kp").value, "\"fast\"");
  issue_at(issues, "plant.parameters.mass_kg");
  EXPECT_FALSE(refused(json::array({1, 2})).empty());
}

TEST(ExperimentConfigRefuses, NaNAndInfiniteNumbers) {
  json doc = base();
  doc["controller"]["parameters"] = {{"Kp", std::numeric_limits<double>::quiet_NaN()}};
  doc["reference"]["value_m"] = std::numeric_limits<double>::infinity();
  const auto issues = refused(doc);
  EXPECT_NE(issue_at(issues, "controller.parameters.Kp").message.find("finite"), std::string::npos);
  issue_at(issues, "reference.value_m");
}

TEST(ExperimentConfigRefuses, NonPositiveSampleTime) {
  for (double Ts : {0.0, -0.001, 5e-6, 0.2}) {
    json doc = base();
    doc["sample_time_s"] = Ts;
    const auto i = issue_at(refused(doc), "sample_time_s");
    EXPECT_NE(i.message.find("[1e-05, 0.1]"), std::string::npos) << i.message;
  }
}

TEST(ExperimentConfigRefuses, ImproperTransferFunction) {
  json doc = base();
  doc["controller"] = json::parse(R"({"type": "transfer-function", "parameters": {"num": [1, 2, 3], "den": [1, 1]}})");
  const auto i = issue_at(refused(doc), "controller.parameters.num");
  EXPECT_NE(i.message.find("improper"), std::string::npos) << i.message;
  doc["controller"]["parameters"]["den"] = {0, 0};
  issue_at(refused(doc), "controller.parameters.den");
}

TEST(ExperimentConfigRefuses, MatrixSizesThatDoNotMatch) {
  json doc = base();
  doc["controller"] = json::parse(R"({"type": "state-space", "parameters": {"A": [[1, 0], [0, 1]], "B": [[1]], "C": [[1, 0, 0]]}})");
  const auto issues = refused(doc);
  EXPECT_NE(issue_at(issues, "controller.parameters.B").message.find("2x1"), std::string::npos);
  EXPECT_NE(issue_at(issues, "controller.parameters.C").message.find("1x2"), std::string::npos);
  doc["controller"]["parameters"]["A"] = json::parse("[[1, 0], [0]]");
  issue_at(refused(doc), "controller.parameters.A[1]");
  json q = base();
  q["plant"] = {{"preset", "quanser-maglev"}};
  q["controller"] = json::parse(R"({"type": "lqr-integral-observer", "parameters": {"Q": [1, 2, 3], "observer_poles": [-1, -2]}})");
  const auto qi = issue_at(refused(q), "controller.parameters.Q");
  EXPECT_NE(qi.message.find("4 entries"), std::string::npos) << qi.message;
}

TEST(ExperimentConfigRefuses, BadValuesWithTheirRange) {
  json doc = base();
  doc["controller"]["parameters"] = {{"output_max", 2.0}};   // beyond the actuator
  doc["reference"] = json::parse(R"({"type": "steps", "steps": [{"time_s": 2, "value_m": 0.004}, {"time_s": 1, "value_m": 0.006}]})");
  doc["plant"]["initial_state"]["gap_m"] = 0.02;              // outside the travel
  const auto issues = refused(doc);
  EXPECT_NE(issue_at(issues, "controller.parameters.output_max").message.find("[0, 1]"), std::string::npos);
  issue_at(issues, "plant.initial_state.gap_m");
  bool steps_reported = false;
  for (const auto& i : issues) steps_reported |= i.message.find("steps[1].time_s") != std::string::npos;
  EXPECT_TRUE(steps_reported);
}

TEST(ExperimentConfigRefuses, ControllerForTheWrongPresetAndUnknownPaperDesign) {
  json doc = base();
  doc["controller"] = {{"type", "fl-pi"}};
  EXPECT_NE(issue_at(refused(doc), "controller.type").message.find("ecp-730"), std::string::npos);
  doc["controller"] = {{"type", "pd"}, {"from_paper", "table-9"}};
  EXPECT_NE(issue_at(refused(doc), "controller.from_paper").message.find("table-4"), std::string::npos);
}

TEST(ExperimentConfigRefuses, AnUnsolvableDesign) {
  json doc = base();
  doc["plant"] = {{"preset", "quanser-maglev"}};
  doc["controller"] = json::parse(R"({"type": "lqr-integral-observer", "parameters": {"Q": [1, 1, 1, 1], "R": 1, "observer_poles": [[-160, 100], [-150, -100]]}})");
  const auto i = issue_at(refused(doc), "controller.parameters");
  EXPECT_NE(i.message.find("conjugate"), std::string::npos) << i.message;
}

TEST(ExperimentConfigRefuses, TheErrorAsJson) {
  json doc = base();
  doc["controller"]["parameters"] = {{"Kp", "x"}};
  try {
    parse_experiment(doc);
    FAIL();
  } catch (const ConfigError& e) {
    const json j = e.to_json();
    EXPECT_EQ(j["issues"][0]["path"], "controller.parameters.Kp");
    EXPECT_EQ(j["issues"][0]["value"], "x");
    EXPECT_NE(std::string(e.what()).find("controller.parameters.Kp = \"x\""), std::string::npos) << e.what();
  }
}

TEST(ExperimentConfigRefuses, RunsLongerThanTheLimit) {
  json doc = base();
  doc["duration_s"] = 3601;
  EXPECT_NE(issue_at(refused(doc), "duration_s").message.find("3600"), std::string::npos);
  maglev::config::ParseOptions o;
  o.max_duration_s = 10;
  doc["duration_s"] = 11;
  try {
    parse_experiment(doc, o);
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.issues()[0].path, "duration_s");
  }
}

TEST(ExperimentConfig, SeededVariationsAreReproducibleAndBounded) {
  json doc = base();
  doc["plant"]["variations"] = {{"mass_kg", 0.1}, {"resistance_Ohm", 0.05}};
  doc["plant"]["seed"] = 42;
  auto a = parse_experiment(doc);
  auto b = parse_experiment(doc);
  EXPECT_EQ(a.plant.model->get("mass_kg"), b.plant.model->get("mass_kg"));
  EXPECT_NE(a.plant.model->get("mass_kg"), 0.0282);
  EXPECT_LE(std::abs(a.plant.model->get("mass_kg") / 0.0282 - 1), 0.1);
  EXPECT_LE(std::abs(a.plant.model->get("resistance_Ohm") / 11.3 - 1), 0.05);
  EXPECT_EQ(a.controller_model->get("mass_kg"), 0.0282);   // the controller does not know
  doc["plant"]["seed"] = 43;
  EXPECT_NE(parse_experiment(doc).plant.model->get("mass_kg"), a.plant.model->get("mass_kg"));
  doc["plant"]["variations"] = {{"mass_kg", 0.9}};
  issue_at(refused(doc), "plant.variations.mass_kg");
  doc["plant"]["variations"] = {{"colour", 0.1}};
  issue_at(refused(doc), "plant.variations.colour");
}
