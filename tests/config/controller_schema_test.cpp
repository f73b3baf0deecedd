// The controller-parameter table (controller_schema.h) is the parser's: every limit, accepted
// value and default it publishes is the one parse_controller() enforces; each type is refused
// on the presets it is not valid for; pole placement places the poles asked for; and every
// suggested start holds the nominal plant at its operating gap.
#include "maglev/config/controller_schema.h"
#include "maglev/config/experiment.h"
#include "maglev/control/loop.h"
#include "maglev/control/lqr_integral_observer.h"
#include "maglev/control/plant.h"
#include "maglev/control/state_feedback.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <complex>

using maglev::config::ConfigError;
using maglev::config::json;
namespace cfg = maglev::config;
namespace ctl = maglev::control;

namespace {

const char* kPresets[] = {"cauca-lowcost", "ecp-730", "quanser-maglev"};

// A working parameter set for a type on a preset: the paper's first design, else the suggested
// start (for designed gains, the LQR alternative only).
json base_parameters(const cfg::ControllerType& t, const ctl::NominalModel& m) {
  for (const auto& d : cfg::paper_designs(m.preset()))
    if (d["type"] == t.type) return d["parameters"];
  json s = cfg::suggested_parameters(t.type, m);
  if (!t.designs.empty()) {
    s.erase("K");
    s.erase("poles");
  }
  return s;
}

json doc_with(const std::string& preset, const std::string& type, const json& params) {
  return {{"plant", {{"preset", preset}}},
          {"controller", {{"type", type}, {"parameters", params}}},
          {"reference", {{"type", "constant"}}},
          {"sample_time_s", 0.001},
          {"duration_s", 0.01}};
}

std::vector<cfg::ConfigIssue> issues_of(const json& doc) {
  try {
    cfg::parse_experiment(doc);
  } catch (const ConfigError& e) {
    return e.issues();
  }
  return {};
}

bool has_issue(const std::vector<cfg::ConfigIssue>& issues, const std::string& path) {
  return std::any_of(issues.begin(), issues.end(), [&](const auto& i) { return i.path == path; });
}

std::string all(const std::vector<cfg::ConfigIssue>& issues) {
  std::string s;
  for (const auto& i : issues) s += i.path + " = " + i.value + ": " + i.message + "\n";
  return s;
}

}  // namespace

TEST(ControllerSchema, EveryTypeOfTheDocumentIsInTheTable) {
  auto m = ctl::make_nominal_model("quanser-maglev");
  const auto types = cfg::controller_types(*m);
  std::vector<std::string> names;
  for (const auto& t : types) names.push_back(t.type);
  EXPECT_EQ(names, (std::vector<std::string>{"pd", "pid", "feedback-linearization", "fl-pi", "fl-switched",
                                             "lqr-integral-observer", "state-feedback", "transfer-function",
                                             "state-space", "open-loop"}));
  const json schema = cfg::controller_schema(*m);
  ASSERT_EQ(schema.size(), types.size());
  for (const auto& t : schema) {
    EXPECT_EQ(t["valid"], t["type"].get<std::string>().rfind("f", 0) != 0) << t["type"];
    bool has_limits = false;
    for (const auto& p : t["parameters"])
      if (p["name"] == "output_max") {
        has_limits = true;
        EXPECT_EQ(p["min"], 0.0);
        EXPECT_EQ(p["max"], 20.0);
        EXPECT_EQ(p["default"], 20.0);
      }
    EXPECT_TRUE(has_limits) << t["type"];
  }
}

// Every number limit of the table is refused just beyond it and accepted at it (inclusive) or
// just inside (exclusive); every choice outside its list is refused; a missing parameter with
// a default expands to that default.
TEST(ControllerSchema, TheParserEnforcesExactlyTheTablesLimits) {
  int checked = 0;
  for (const char* preset : kPresets) {
    auto m = ctl::make_nominal_model(preset);
    for (const auto& t : cfg::controller_types(*m)) {
      if (std::find(t.presets.begin(), t.presets.end(), preset) == t.presets.end()) continue;
      const json base = base_parameters(t, *m);
      ASSERT_TRUE(issues_of(doc_with(preset, t.type, base)).empty())
          << preset << " " << t.type << ":\n" << all(issues_of(doc_with(preset, t.type, base)));
      const json expanded = cfg::parse_experiment(doc_with(preset, t.type, base)).document["controller"]["parameters"];
      for (const auto& p : t.parameters) {
        if (!p.design.empty() && p.design != "lqr") continue;
        const std::string path = "controller.parameters." + p.name;
        SCOPED_TRACE(std::string(preset) + " " + t.type + " " + p.name);
        if (p.kind == "number") {
          for (int side = 0; side < 2; ++side) {
            const auto lim = side == 0 ? p.min : p.max;
            if (!lim) continue;
            const bool excl = side == 0 ? p.min_exclusive : p.max_exclusive;
            const double step = std::max(1e-9, std::abs(*lim) * 1e-6);
            json bad = base;
            bad[p.name] = excl ? *lim : (side == 0 ? *lim - step : *lim + step);
            EXPECT_TRUE(has_issue(issues_of(doc_with(preset, t.type, bad)), path)) << bad[p.name];
            ++checked;
            json good = base;
            good[p.name] = excl ? (side == 0 ? *lim + step : *lim - step) : *lim;
            // a limit of a parameter beside another (output_min below output_max) is checked alone
            if (p.name == "output_min" && side == 1) continue;
            if (p.name == "output_max" && side == 0) continue;
            EXPECT_FALSE(has_issue(issues_of(doc_with(preset, t.type, good)), path)) << good[p.name];
          }
        } else if (p.kind == "choice") {
          json bad = base;
          bad[p.name] = "no-such-choice";
          EXPECT_TRUE(has_issue(issues_of(doc_with(preset, t.type, bad)), path));
          ++checked;
          for (const auto& c : p.choices) {
            if (p.name == "input" && c != "error") continue;   // another input changes the matrices' sizes
            json good = base;
            good[p.name] = c;
            EXPECT_FALSE(has_issue(issues_of(doc_with(preset, t.type, good)), path)) << c;
          }
        } else if ((p.kind == "vector" || p.kind == "matrix" || p.kind == "poles") && p.length) {
          json bad = base;
          bad[p.name] = json::array();
          for (size_t k = 0; k <= *p.length; ++k) bad[p.name].push_back(-1.0);
          EXPECT_TRUE(has_issue(issues_of(doc_with(preset, t.type, bad)), path)) << "one too many";
          ++checked;
          if (p.min) {   // an entry below its limit
            json neg = base;
            neg[p.name] = json::array();
            for (size_t k = 0; k < *p.length; ++k) neg[p.name].push_back(k == 0 ? *p.min - 1.0 : *p.min + 1.0);
            EXPECT_TRUE(has_issue(issues_of(doc_with(preset, t.type, neg)), path + "[0]"));
          }
        }
        if (!p.default_value.is_null() && p.design.empty()) {
          json without = base;
          without.erase(p.name);
          const json e = cfg::parse_experiment(doc_with(preset, t.type, without)).document["controller"]["parameters"];
          EXPECT_EQ(e[p.name], p.default_value);
        }
        if (p.required && p.design.empty()) {
          json without = base;
          without.erase(p.name);
          EXPECT_TRUE(has_issue(issues_of(doc_with(preset, t.type, without)), path));
        }
        (void)expanded;
      }
    }
  }
  EXPECT_GT(checked, 100);
}

TEST(ControllerSchema, ATypeIsRefusedOnThePresetsItIsNotValidFor) {
  for (const char* preset : kPresets) {
    auto m = ctl::make_nominal_model(preset);
    for (const auto& t : cfg::controller_types(*m)) {
      const bool valid = std::find(t.presets.begin(), t.presets.end(), preset) != t.presets.end();
      const auto issues = issues_of(doc_with(preset, t.type, base_parameters(t, *m)));
      EXPECT_EQ(has_issue(issues, "controller.type"), !valid) << preset << " " << t.type << "\n" << all(issues);
    }
  }
}

TEST(ControllerSchema, PolePlacementPlacesThePolesAskedFor) {
  for (const char* preset : kPresets) {
    auto m = ctl::make_nominal_model(preset);
    for (const char* type : {"state-feedback", "lqr-integral-observer"}) {
      SCOPED_TRACE(std::string(preset) + " " + type);
      json p = cfg::suggested_parameters(type, *m);
      const json poles = p["poles"];
      p.erase("Q");
      p.erase("R");
      p.erase("K");
      auto ex = cfg::parse_experiment(doc_with(preset, type, p));
      EXPECT_EQ(ex.document["controller"]["parameters"]["poles"], poles);
      const ctl::ComplexVector got =
          std::string(type) == "state-feedback"
              ? dynamic_cast<ctl::StateFeedbackController&>(*ex.controller).design().closed_loop_poles
              : dynamic_cast<ctl::LqrIntegralObserverController&>(*ex.controller).design().closed_loop_poles;
      ASSERT_EQ(static_cast<size_t>(got.size()), poles.size());
      for (const auto& want : poles) {
        const std::complex<double> w = want.is_number() ? std::complex<double>(want.get<double>(), 0.0)
                                                        : std::complex<double>(want[0].get<double>(), want[1].get<double>());
        double best = 1e300;
        for (Eigen::Index i = 0; i < got.size(); ++i) best = std::min(best, std::abs(got(i) - w));
        EXPECT_LT(best, 1e-6 * std::max(1.0, std::abs(w))) << w;
      }
    }
  }
  // A wrong number of poles and poles that cannot be placed are refused at the field.
  auto m = ctl::make_nominal_model("cauca-lowcost");
  EXPECT_TRUE(has_issue(issues_of(doc_with("cauca-lowcost", "state-feedback", {{"poles", {-1.0, -2.0}}})),
                        "controller.parameters.poles"));
  EXPECT_TRUE(has_issue(issues_of(doc_with("cauca-lowcost", "state-feedback", {{"poles", {-1.0, {-2.0, 1.0}, {-2.0, 3.0}}}})),
                        "controller.parameters.poles"));
  // Two designs at once: the unread one is an unknown field.
  EXPECT_TRUE(has_issue(issues_of(doc_with("cauca-lowcost", "state-feedback", {{"poles", {-80.0, -60.0, -40.0}}, {"Q", {1.0, 1.0, 1.0}}})),
                        "controller.parameters.Q"));
}

// Each suggested start (and each gain design of the designed laws) holds the nominal plant:
// from 0.5 mm off the operating gap, no contact with the stops and within 0.3 mm after 2 s.
TEST(ControllerSchema, SuggestedStartsHoldTheNominalPlant) {
  int runs = 0;
  for (const char* preset : kPresets) {
    auto m = ctl::make_nominal_model(preset);
    for (const auto& t : cfg::controller_types(*m)) {
      if (t.type == "open-loop" || std::find(t.presets.begin(), t.presets.end(), preset) == t.presets.end()) continue;
      const json sugg = cfg::suggested_parameters(t.type, *m);
      if (sugg.empty()) continue;
      std::vector<std::string> designs = t.designs.empty() ? std::vector<std::string>{""} : t.designs;
      for (const auto& d : designs) {
        SCOPED_TRACE(std::string(preset) + " " + t.type + " " + d);
        json p = sugg;
        for (const auto& spec : t.parameters)
          if (!spec.design.empty() && spec.design != d) p.erase(spec.name);
        const double op = m->operating_gap_m();
        json doc = doc_with(preset, t.type, p);
        doc["plant"]["initial_state"] = {{"gap_m", op + 5e-4}};
        doc["reference"] = {{"type", "constant"}, {"value_m", op}};
        doc["duration_s"] = 2.0;
        auto ex = cfg::parse_experiment(doc);
        ctl::NominalPlant plant(ex.plant.model->clone(), ex.plant.initial_state, ex.sample_time_s);
        ctl::Loop loop(plant, *ex.controller, *ex.reference, ex.duration_s);
        loop.run();
        EXPECT_EQ(plant.events().contact_events, 0);
        const auto& tr = loop.trace();
        const double gap = tr.column("gap_m").back();
        EXPECT_NEAR(gap, op, 3e-4);
        ++runs;
      }
    }
  }
  EXPECT_GE(runs, 20);
}
