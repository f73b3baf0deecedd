// The design views' predicted run (config::design_views, "prediction") against the simulated
// nonlinear plant: for a small reference step the linear model must say what the plant does.
// Each law is run on its preset with the rig's non-idealities off (no noise, quantization or
// friction), and the step's response (the gap minus its value just before the step) compared,
// sample for sample, with the prediction's. This checks the discrete loops the views build:
// the PID's sums and differences, a student's transfer function as discretized, the state
// feedback's velocity filter, the integral law (its observer taken as converged: the one
// approximation, worth 3 % here), the feedback-linearized loop. Seen when written: 0.02 % to
// 2.9 %; a PD with the derivative on the error kicks the ball far enough on the step for the
// plant's curvature to show (4.8 %), so the PD here differentiates the measurement.
#include "maglev/config/design_views.h"
#include "maglev/sim/batch.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

using maglev::config::json;

namespace {

struct Case {
  const char* name;
  json plant;
  json controller;
  double r0, step;      // m
  double tolerance;     // of the step
};

// The largest difference between the simulated and the predicted step response over the 1 s
// after a step at t = 3 s (time for a law's integral to wind up from zero), as a fraction of the
// response's largest excursion (a PD's derivative kick on the step sends the ball several steps
// away). Compared at the prediction's samples (every third: it has at most 2000 points).
double worst_difference(const Case& c) {
  json doc = {{"plant", c.plant}, {"controller", c.controller},
              {"reference", {{"type", "steps"}, {"initial_m", c.r0}, {"steps", {{{"time_s", 3.0}, {"value_m", c.r0 + c.step}}}}}},
              {"sample_time_s", 0.001}, {"duration_s", 4.0}};
  // from rest where the law settles (a PD's steady-state error), as the prediction starts
  const double settled =
      maglev::config::design_views(maglev::config::parse_experiment(doc, maglev::sim::parse_options()), json::object())["operating_gap_m"];
  doc["plant"]["initial_state"] = {{"gap_m", settled}};
  const auto run = maglev::sim::run_batch(doc);
  const json v = maglev::config::design_views(run.experiment, json::object());
  const json& p = v["prediction"];
  EXPECT_EQ(p["stride"], 2);
  const auto& trace = run.loop->trace();
  const auto t = trace.column("t_s");
  const auto gap = trace.column("gap_m");
  const size_t before = 1499;   // t = 2.998 s, the last point before the step
  const auto at = [&](size_t i) { return static_cast<size_t>(std::llround(p["t_s"][i].get<double>() / 0.001)); };
  EXPECT_NEAR(p["t_s"][before].get<double>(), 2.998, 1e-9);
  const double sim0 = gap[at(before)], pred0 = p["gap_m"][before].get<double>();
  double worst = 0.0, excursion = std::abs(c.step);
  for (size_t i = before; i < p["gap_m"].size(); ++i) {
    const size_t k = at(i);
    EXPECT_NEAR(p["t_s"][i].get<double>(), t[k], 1e-9);
    worst = std::max(worst, std::abs((gap[k] - sim0) - (p["gap_m"][i].get<double>() - pred0)));
    excursion = std::max(excursion, std::abs(p["gap_m"][i].get<double>() - pred0));
  }
  return worst / excursion;
}

}  // namespace

TEST(DesignPrediction, ASmallStepOfTheLinearModelIsWhatThePlantDoes) {
  const json ideal_ecp = {{"preset", "ecp-730"}, {"parameters", {{"quantization_m", 0.0}, {"static_friction_ratio", 0.0}, {"coulomb_friction_ratio", 0.0}}}};
  const std::vector<Case> cases = {
      {"cauca PD (seed 000, Table 4, filtered, derivative on the measurement)", {{"preset", "cauca-lowcost"}},
       {{"type", "pd"}, {"parameters", {{"Kp", -0.643}, {"Td_s", 0.079}, {"offset", 0.295}, {"error_unit", "cm"}, {"derivative_filter_s", 5e-4},
                                  {"derivative_on", "measurement"}}}},
       0.005, 0.01e-3, 0.03},
      {"quanser PID", {{"preset", "quanser-maglev"}},
       {{"type", "pid"}, {"parameters", {{"Kp", -1440.0}, {"Td_s", 0.0534}, {"Ti_s", 2.0}, {"offset", 10.95}}}}, 0.009, 0.01e-3, 0.03},
      {"quanser transfer function (the PD as Kp((tau+Td)s+1)/(tau s+1))", {{"preset", "quanser-maglev"}},
       {{"type", "transfer-function"}, {"parameters", {{"num", {-1440.0 * (0.002 + 0.0534), -1440.0}}, {"den", {0.002, 1.0}}, {"offset", 10.95}}}},
       0.009, 0.01e-3, 0.03},
      {"quanser CORi (LQR + integral + observer)", {{"preset", "quanser-maglev"}},
       {{"type", "lqr-integral-observer"}, {"from_paper", "cori"}}, 0.009, 0.01e-3, 0.03},
      {"quanser CREM (state feedback, the velocity from its filter)", {{"preset", "quanser-maglev"}},
       {{"type", "state-feedback"}, {"from_paper", "crem"}}, 0.009, 0.01e-3, 0.03},
      {"ecp-730 feedback linearization", ideal_ecp, {{"type", "feedback-linearization"}, {"from_paper", "paper"}}, 0.02, 0.01e-3, 0.05},
      {"ecp-730 FL + PI", ideal_ecp, {{"type", "fl-pi"}, {"from_paper", "paper"}}, 0.02, 0.01e-3, 0.05},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const double worst = worst_difference(c);
    EXPECT_LT(worst, c.tolerance) << c.name << ": worst difference " << worst * 100 << " % of the excursion";
    std::printf("%-70s worst %.3f %% of the step\n", c.name, worst * 100);
  }
}
