// Feedback linearization + nonlinear observer of seed 001 and its outer loops
// (equations in feedback_linearization.h).
#include "maglev/control/feedback_linearization.h"

#include "maglev/control/discretize.h"

#include <cmath>
#include <sstream>

namespace maglev::control {
namespace {
void require_finite_positive(double v, const char* field, bool allow_zero = false) {
  if (std::isfinite(v) && (v > 0.0 || (allow_zero && v == 0.0))) return;
  std::ostringstream os;
  os << field << " = " << v << ": must be a finite number " << (allow_zero ? ">= 0" : "> 0");
  throw ParameterError(os.str());
}
}  // namespace

FeedbackLinearizationController::FeedbackLinearizationController(
    const FeedbackLinearizationParams& p, FlMode mode)
    : Controller(p.sample_time_s, p.output_min, p.output_max), p_(p), mode_(mode) {
  require_finite_positive(p.mass_kg, "model.mass_kg");
  require_finite_positive(p.gravity_m_s2, "model.gravity_m_s2");
  require_finite_positive(p.a_m, "model.a_m");
  require_finite_positive(p.b_V_N_m4, "model.b_V_N_m4");
  require_finite_positive(p.c1_per_s, "model.c1_per_s", true);
  require_finite_positive(p.k1, "k1");
  require_finite_positive(p.k2, "k2");
  require_finite_positive(p.h1, "h1");
  require_finite_positive(p.h2, "h2");
  if (mode != FlMode::fl) {
    require_finite_positive(p.kp, "kp", true);
    require_finite_positive(p.ki, "ki", true);
  }
  if (mode == FlMode::fl_switched) {
    require_finite_positive(p.lead_gain, "lead_gain");
    require_finite_positive(p.lead_zero_rad_s, "lead_zero_rad_s");
    require_finite_positive(p.lead_pole_rad_s, "lead_pole_rad_s");
    require_finite_positive(p.e_band_m, "e_band_m");
    require_finite_positive(p.de_band_m_per_s, "de_band_m_per_s");
  }

  // Observer: x̂' = Ao x̂ + Bo (y, w), discretized exactly for inputs held over a sample.
  StateSpace obs;
  obs.A = Matrix{{-p.h1, 1.0}, {-p.h2, -p.c1_per_s}};
  obs.B = Matrix{{p.h1, 0.0}, {p.h2, 1.0}};
  obs.C = Matrix::Identity(2, 2);
  obs.D = Matrix::Zero(2, 2);
  const StateSpace d = c2d(obs, sample_time_s(), Discretization::zoh);
  Phi_ = d.A;
  Gamma_ = d.B;

  // Lead-lag by Tustin: u_b[k] = −a·u_b[k−1] + b0·e[k] + b1·e[k−1], kept as a state xb_ = u_b.
  const double c = 2.0 / sample_time_s();
  const double z = p.lead_zero_rad_s, pl = p.lead_pole_rad_s, K = p.lead_gain;
  lead_b0_ = K * (c + z) / (c + pl);
  lead_b1_ = K * (z - c) / (c + pl);
  lead_a_ = (pl - c) / (c + pl);

  switch (mode_) {
    case FlMode::fl:
      set_estimate_names({"gap_estimate_m", "velocity_estimate_m_per_s"});
      break;
    case FlMode::fl_pi:
      set_estimate_names({"gap_estimate_m", "velocity_estimate_m_per_s", "error_integral_m_s",
                          "linearized_reference_m"});
      break;
    case FlMode::fl_switched:
      set_estimate_names({"gap_estimate_m", "velocity_estimate_m_per_s", "error_integral_m_s",
                          "linearized_reference_m", "in_switching_region"});
      break;
  }
  reset();
}

std::string_view FeedbackLinearizationController::type() const {
  switch (mode_) {
    case FlMode::fl: return "feedback-linearization";
    case FlMode::fl_pi: return "fl-pi";
    case FlMode::fl_switched: return "fl-switched";
  }
  return "feedback-linearization";
}

void FeedbackLinearizationController::reset() {
  xhat_.setZero();
  xa_ = 0.0;
  xb_ = 0.0;
  prev_e_ = 0.0;
  prev_r_ = 0.0;
  in_region_ = false;
  u_as_ = 0.0;
  first_ = true;
  last_ = Command{};
  for (double& v : estimates_) v = 0.0;
}

Command FeedbackLinearizationController::step(const Measurement& m, double r) {
  const double y = m.gap_m;
  if (!std::isfinite(y) || !std::isfinite(r)) {
    Command held = last_;
    held.status = StepStatus::invalid_measurement;
    return held;
  }
  const double Ts = sample_time_s();
  const double e = r - y;
  if (first_) {
    xhat_ << y, 0.0;
    prev_r_ = r;
    prev_e_ = e;
    // Start the lead-lag at its steady state for the first error (no kick).
    xb_ = p_.lead_gain * p_.lead_zero_rad_s / p_.lead_pole_rad_s * e;
    first_ = false;
  }

  double r_u = r;
  double ea = e;
  if (mode_ == FlMode::fl_pi) {
    r_u = p_.kp * e + p_.ki * xa_;
  } else if (mode_ == FlMode::fl_switched) {
    const double de = (r - prev_r_) / Ts - xhat_(1);
    const bool inside = std::abs(e) <= p_.e_band_m && std::abs(de) <= p_.de_band_m_per_s;
    xb_ = -lead_a_ * xb_ + lead_b0_ * e + lead_b1_ * prev_e_;
    if (inside && !in_region_) u_as_ = p_.ki * xa_;   // freeze the integral path on entry
    in_region_ = inside;
    if (inside) {
      ea = 0.0;
      r_u = u_as_ + xb_;
    } else {
      r_u = p_.ki * xa_ + p_.kp * e;
    }
  }

  const double x1 = xhat_(0), x2 = xhat_(1);
  const double v = -p_.k2 * x2 - p_.k1 * (x1 - r_u);
  const double s = x1 + p_.a_m;
  const double unsat = p_.mass_kg * p_.b_V_N_m4 * s * s * s * s * (p_.c1_per_s * x2 + p_.gravity_m_s2 + v);
  const Command c = finish(unsat);

  // Advance the observer with the command actually applied.
  const double sy = y + p_.a_m;
  const double w = -p_.gravity_m_s2 + c.value / (p_.mass_kg * p_.b_V_N_m4 * sy * sy * sy * sy);
  const Eigen::Vector2d in(y, w);
  xhat_ = Phi_ * xhat_ + Gamma_ * in;

  // The trace gets the states this sample's command was computed from.
  estimates_[0] = x1;
  estimates_[1] = x2;
  if (mode_ != FlMode::fl) {
    estimates_[2] = xa_;
    estimates_[3] = r_u;
    xa_ += Ts * ea;
  }
  prev_e_ = e;
  prev_r_ = r;
  if (mode_ == FlMode::fl_switched) estimates_[4] = in_region_ ? 1.0 : 0.0;
  last_ = c;
  return c;
}

}  // namespace maglev::control
