// CREM: state feedback on measured gap and current with a filtered velocity (seed 002),
// generalized to any preset through its nominal model.
#include "maglev/control/state_feedback.h"

#include "maglev/control/lqr.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace maglev::control {
namespace {
std::string sizes(Eigen::Index r, Eigen::Index c) {
  std::ostringstream os;
  os << r << "x" << c;
  return os.str();
}
}  // namespace

StateFeedbackController::StateFeedbackController(const NominalModel& model,
                                                 const StateFeedbackParams& p)
    : Controller(p.sample_time_s, std::isnan(p.output_min) ? model.input_min() : p.output_min,
                 std::isnan(p.output_max) ? model.input_max() : p.output_max),
      model_(model.clone()),
      p_(p) {
  n_ = model.states();
  gap_ = model.gap_index();
  vel_ = model.velocity_index();
  cur_ = model.current_index();
  order_ = gap_first_order(model);
  const double z0 = std::isnan(p.operating_gap_m) ? model.operating_gap_m() : p.operating_gap_m;
  const Equilibrium eq = model.equilibrium(z0);
  const StateSpace lin = to_gap_first(model.linearize(eq.x, eq.u).sys, order_);

  if (!std::isfinite(p.velocity_filter_tau_s) || p.velocity_filter_tau_s < 0.0) {
    std::ostringstream os;
    os << "velocity_filter_tau_s = " << p.velocity_filter_tau_s << ": must be a finite number >= 0";
    throw ParameterError(os.str());
  }
  if (p.K) {
    if (p.K->rows() != 1 || p.K->cols() != n_)
      throw ParameterError("K: must be " + sizes(1, n_) + ", got " + sizes(p.K->rows(), p.K->cols()));
    if (!p.K->allFinite()) throw ParameterError("K: must hold finite numbers");
    design_.K = *p.K;
    design_.closed_loop_poles = (lin.A - lin.B * design_.K).eigenvalues();
  } else {
    Matrix Q;
    if (p.Q_full.size() > 0) {
      if (p.Q_full.rows() != n_ || p.Q_full.cols() != n_)
        throw ParameterError("Q: a full weight matrix must be " + sizes(n_, n_));
      Q = p.Q_full;
    } else {
      if (p.Q.size() != n_)
        throw ParameterError("Q: must have " + std::to_string(n_) + " diagonal weights, got " +
                             std::to_string(p.Q.size()));
      for (Eigen::Index k = 0; k < n_; ++k)
        if (!std::isfinite(p.Q(k)) || p.Q(k) < 0.0)
          throw ParameterError("Q[" + std::to_string(k) + "]: must be a finite number >= 0");
      Q = p.Q.asDiagonal();
    }
    if (!std::isfinite(p.R) || p.R <= 0.0) {
      std::ostringstream os;
      os << "R = " << p.R << ": must be a finite number > 0";
      throw ParameterError(os.str());
    }
    const LqrResult r = lqr(lin.A, lin.B, Q, Matrix::Constant(1, 1, p.R));
    design_.K = r.K;
    design_.closed_loop_poles = r.closed_loop_poles;
  }
  design_.operating_gap_m = z0;
  design_.u_eq = eq.u;
  design_.x_eq = eq.x;

  const double Ts = sample_time_s(), tau = p.velocity_filter_tau_s;
  if (tau > 0.0) {   // s/(τs + 1) by Tustin: v[k] = a v[k−1] + b (y[k] − y[k−1])
    const double c = 2.0 / Ts;
    filt_a_ = -(1.0 - tau * c) / (tau * c + 1.0);
    filt_b_ = c / (tau * c + 1.0);
  } else {
    filt_a_ = 0.0;
    filt_b_ = 1.0 / Ts;
  }
  x_ = Vector::Zero(n_);
  xr_ = Vector::Zero(n_);
  set_estimate_names({"velocity_estimate_m_per_s"});
  reset();
}

void StateFeedbackController::reset() {
  v_ = 0.0;
  prev_y_ = 0.0;
  first_ = true;
  last_ = Command{};
  last_.value = std::clamp(design_.u_eq, output_min(), output_max());
  estimates_[0] = 0.0;
}

Command StateFeedbackController::step(const Measurement& m, double r) {
  const bool need_current = cur_ >= 0;
  if (!std::isfinite(m.gap_m) || !std::isfinite(r) || (need_current && !std::isfinite(m.current_A))) {
    Command held = last_;
    held.status = StepStatus::invalid_measurement;
    return held;
  }
  if (first_) {
    prev_y_ = m.gap_m;
    v_ = 0.0;
    first_ = false;
  }
  v_ = filt_a_ * v_ + filt_b_ * (m.gap_m - prev_y_);
  prev_y_ = m.gap_m;

  x_(gap_) = m.gap_m;
  x_(vel_) = v_;
  if (need_current) x_(cur_) = m.current_A;

  double ur = design_.u_eq;
  if (p_.reference_form == ReferenceForm::equilibrium) {
    const double rc = std::clamp(r, model_->gap_min_m(), model_->gap_max_m());
    model_->equilibrium_at(rc, xr_.data(), ur);
  } else {
    xr_ = design_.x_eq;
    xr_(gap_) = r;
  }
  double fb = 0.0;
  for (int k = 0; k < n_; ++k) {
    const int mi = order_[static_cast<size_t>(k)];
    fb += design_.K(0, k) * (x_(mi) - xr_(mi));
  }
  const Command c = finish(ur - fb);
  estimates_[0] = v_;
  last_ = c;
  return c;
}

}  // namespace maglev::control
