// Identification experiments of the papers (docs/identification.md), run on the simulated rig
// through the core's Loop, with the analysis that fits the model:
//
//   equilibrium-sweep (seed 000, cauca-lowcost): hold the ball at a list of gaps, average the
//       measured gap, coil current and command; fit c of m·g·y² = c·i² and the line
//       u_eq = slope·y[cm] + intercept of eq. 18.
//   amplifier-map (seed 000, cauca-lowcost): ball absent; step the duty u, record the settled
//       current; fit G(u) = R·i = gain·max(0, u − dead_zone).
//   static-sweep (seed 001, ecp-730): hold the magnet at a list of heights; fit eq. 5,
//       u = m·g·b·(y + a)⁴, for a and b.
//   c1-step (seed 001, ecp-730): a step of r under the cancelling law of eq. 6; c1 from the
//       overshoot of y/r = kp/(s² + c1·s + kp).
//
// The analysis only sees what a student sees on the rig (the measured gap and current, the
// command) and the controller's model (m, g, R: the parameters the student measured with a
// scale and an ohmmeter); it never reads the true plant's parameters.
#pragma once

#include "maglev/config/experiment.h"
#include "maglev/control/controller.h"

#include <nlohmann/json.hpp>

#include <limits>
#include <string>
#include <vector>

namespace maglev::sim {

// The identification experiment types, in document order.
const std::vector<std::string>& identification_types();

// Validates and runs an identification document; returns
//   { "document": the expanded document (every default explicit),
//     "points": [...the measured points...],
//     "fit": {...the fitted parameters, with units, and their residuals...},
//     "warnings": [...points left out, saturation...] }
// and per type: "holding_controller" (the sweeps), "conditions" (amplifier-map: how the ball
// is absent), "controller" and "events" (c1-step; its "points" are the response every 5 ms).
// Throws config::ConfigError listing every problem of a bad document (paths, values and what
// is accepted), before anything runs.
nlohmann::json run_identification(const nlohmann::json& document);

// ---- the analysis pieces, exposed for tests ------------------------------------------------

// Least-squares line y = slope·x + intercept; rms of the residuals. Needs two distinct x.
struct LineFit {
  double slope = 0.0, intercept = 0.0, rms_residual = 0.0;
};
LineFit fit_line(const std::vector<double>& x, const std::vector<double>& y);

// ζ from the overshoot of a second-order step response (OS as a fraction, 0 < OS < 1):
// ζ = −ln(OS) / sqrt(π² + ln²(OS)).
double damping_from_overshoot(double overshoot);

// The step of the cancelling law as the c1-step analysis models it: the plant of eq. 3 under
// u = m·b·(y_k + a)⁴·(kp·(r − y_k) + g), the command held over each sample of length Ts, so that
//   y'' = −c1·y' − g + (kp·(r − y_k) + g)·((y_k + a)/(y + a))⁴    between samples.
// With a_m NaN the last factor is taken as 1 (the linear sampled model
// y'' = −c1·y' + kp·(r − y_k)). The step goes from rest at from_m to to_m at sample 0; the
// response is sampled, smoothed by a centred moving average of `smoothing` samples (odd) and
// its overshoot is (peak − to)/(to − from) over `samples` samples.
struct StepModel {
  double kp = 1124.0;
  double sample_time_s = 1e-3;
  long samples = 3000;
  int smoothing = 1;
  double a_m = std::numeric_limits<double>::quiet_NaN();
  double gravity_m_s2 = 9.81;
  double from_m = 0.0, to_m = 1.0;
};
// Overshoot (fraction) of that response for a given c1. Integrated with RK4, 20 steps a sample.
double sampled_overshoot(double c1, const StepModel& model);
// The c1 whose sampled_overshoot equals `overshoot` (bisection on [0, 4·sqrt(kp)], where the
// overshoot decreases with c1); NaN when no c1 in that range gives it.
double c1_from_sampled_overshoot(double overshoot, const StepModel& model);

// The cancelling law of seed 001, eq. 6: u = m·b·(x1 + a)⁴·(kp·(r − x1) + g), with x1 the
// measured gap (no filter: the law has no velocity term, so the measurement enters once,
// unfiltered, as in the paper). With the model equal to the plant, y/r = kp/(s² + c1·s + kp).
class CancellingLawController final : public control::Controller {
 public:
  // Throws control::ParameterError for parameters that are not finite, kp ≤ 0, or m, b ≤ 0.
  CancellingLawController(double mass_kg, double gravity_m_s2, double a_m, double b_V_N_m4, double kp,
                          double sample_time_s, double output_min, double output_max);
  std::string_view type() const override { return "cancelling-law"; }
  void reset() override;
  control::Command step(const control::Measurement& m, double reference_m) override;

 private:
  double mb_, g_, a_, kp_;
  control::Command last_{};
};

}  // namespace maglev::sim
