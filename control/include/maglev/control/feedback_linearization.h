// Feedback linearization of the ECP 730 repulsive maglev with the nonlinear observer of
// seed 001, and its two outer loops:
//
//  fl:   u = m·b·(x̂1 + a)⁴·(c1·x̂2 + g + v),  v = −k2·x̂2 − k1·(x̂1 − r_u),  r_u = r
//        (eq. 9–10; eq. 9 as printed adds g twice, this form gives the stated poles −16, −84)
//  fl-pi: r_u = C(s)·e with C(s) = (kp·s + ki)/s = (9.751·s + 59.96)/s, e = r − y   (eq. 17)
//  fl-switched (eq. 18–19, complementary regions):
//        S = { |e| ≤ e_band_m and |ė| ≤ de_band_m_per_s }   (0.4 mm and 1 mm/s: the paper's
//        0.04 cm and 0.1 cm/s)
//        outside S: r_u = u_a = ki·x_a + kp·e,   x_a' = e
//        inside S:  x_a frozen, r_u = u_aS + u_b, u_aS = ki·x_a at entry, u_b = lead-lag on e,
//                   C_b(s) = lead_gain·(s + lead_zero)/(s + lead_pole) = 18.8286(s + 50.55)/(s + 100)
//        The lead-lag runs at every sample (Tustin) so that switching is bumpless; ė is the
//        observer's: ė = Δr/Ts − x̂2.
//
// Observer (eq. 14), run once per sample after the command is known:
//   x̂1' = x̂2 + h1·(y − x̂1),   x̂2' = −c1·x̂2 − g + u/(m·b·(y + a)⁴) + h2·(y − x̂1)
// It is linear in x̂ with inputs (y, w = −g + u/(m b (y + a)⁴)) held over a sample, so it is
// discretized exactly (zero-order hold) at construction. The first step after reset() starts
// it at x̂ = (y, 0). The integrator x_a advances by forward Euler.
// The command is clamped to [output_min, output_max]; the observer sees the clamped command.
#pragma once

#include "maglev/control/controller.h"

#include <Eigen/Dense>

namespace maglev::control {

enum class FlMode : std::uint8_t { fl, fl_pi, fl_switched };

struct FeedbackLinearizationParams {
  // The controller's model of the plant (ecp-730 nominal values by default).
  double mass_kg = 0.14099, gravity_m_s2 = 9.81, a_m = 0.0717184, b_V_N_m4 = 16163.0,
         c1_per_s = 8.563;
  double k1 = 1344.0, k2 = 100.0;            // inner linear loop (1/s², 1/s)
  double h1 = 190.0, h2 = 8360.0;            // observer gains (1/s, 1/s²)
  double kp = 9.751, ki = 59.96;             // outer PI (fl-pi, fl-switched)
  double lead_gain = 18.8286, lead_zero_rad_s = 50.55, lead_pole_rad_s = 100.0;
  double e_band_m = 4e-4, de_band_m_per_s = 1e-3;
  double output_min = -3.5, output_max = 3.5;
  double sample_time_s = 1e-3;
};

class FeedbackLinearizationController final : public Controller {
 public:
  FeedbackLinearizationController(const FeedbackLinearizationParams& p, FlMode mode);
  std::string_view type() const override;
  void reset() override;
  Command step(const Measurement& m, double reference_m) override;
  const FeedbackLinearizationParams& params() const { return p_; }
  FlMode mode() const { return mode_; }

 private:
  FeedbackLinearizationParams p_;
  FlMode mode_;
  Eigen::Matrix2d Phi_;            // observer transition over one sample
  Eigen::Matrix2d Gamma_;          // input matrix for (y, w)
  Eigen::Vector2d xhat_;
  double xa_ = 0.0;                // outer integrator state (m·s)
  double xb_ = 0.0;                // lead-lag state (Tustin)
  double lead_a_ = 0.0, lead_b0_ = 0.0, lead_b1_ = 0.0;  // Tustin coefficients
  double prev_e_ = 0.0, prev_r_ = 0.0;
  bool in_region_ = false;
  double u_as_ = 0.0;
  bool first_ = true;
  Command last_{};
};

}  // namespace maglev::control
