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

#include <string>
#include <vector>

namespace maglev::sim {

// The identification experiment types, in document order.
const std::vector<std::string>& identification_types();

// Validates and runs an identification document; returns
//   { "document": the expanded document (every default explicit),
//     "points": [...the measured points...],
//     "fit": {...the fitted parameters, with units, and their residuals...},
//     "warnings": [...] }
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

// Overshoot (fraction) of the sampled step response of y'' = −c1·y' + kp·(r − y_k), the input
// held over each sample of length Ts (the cancelling law of eq. 6 on the rig, without the
// nonlinearity), from rest at 0 to a unit step, over `samples` samples, after a centred moving
// average of `smoothing` samples (odd), as the c1-step analysis measures it.
double sampled_overshoot(double c1, double kp, double Ts, long samples, int smoothing);

// The c1 whose sampled_overshoot equals `overshoot` (bisection on [0, 4·sqrt(kp)]); NaN when
// no c1 in that range gives it.
double c1_from_sampled_overshoot(double overshoot, double kp, double Ts, long samples, int smoothing);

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
