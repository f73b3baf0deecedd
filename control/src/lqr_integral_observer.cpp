// CORi: LQR on the integral-augmented state with a reduced-order observer (seed 002, eq. 23–33),
// generalized to any preset through its nominal model in gap-first coordinates.
#include "maglev/control/lqr_integral_observer.h"

#include "maglev/control/discretize.h"
#include "maglev/control/lqr.h"
#include "maglev/control/place.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace maglev::control {

std::string estimate_name(const std::string& state_name) {
  if (state_name == "coil_current_A") return "current_estimate_A";
  if (state_name == "gap_m") return "gap_estimate_m";
  if (state_name == "velocity_m_per_s") return "velocity_estimate_m_per_s";
  const auto pos = state_name.rfind('_');
  if (pos == std::string::npos) return state_name + "_estimate";
  return state_name.substr(0, pos) + "_estimate" + state_name.substr(pos);
}

namespace {
std::string sizes(Eigen::Index r, Eigen::Index c) {
  std::ostringstream os;
  os << r << "x" << c;
  return os.str();
}

Matrix weight_matrix(const Vector& diag, const Matrix& full, Eigen::Index n) {
  if (full.size() > 0) {
    if (full.rows() != n || full.cols() != n)
      throw ParameterError("Q: a full weight matrix must be " + sizes(n, n) + ", got " +
                           sizes(full.rows(), full.cols()));
    return full;
  }
  if (diag.size() != n)
    throw ParameterError("Q: must have " + std::to_string(n) + " diagonal weights, got " +
                         std::to_string(diag.size()));
  for (Eigen::Index k = 0; k < n; ++k)
    if (!std::isfinite(diag(k)) || diag(k) < 0.0)
      throw ParameterError("Q[" + std::to_string(k) + "]: must be a finite number >= 0");
  return diag.asDiagonal();
}
}  // namespace

LqrIntegralObserverController::LqrIntegralObserverController(const NominalModel& model,
                                                             const LqrIntegralObserverParams& p)
    : Controller(p.sample_time_s, std::isnan(p.output_min) ? model.input_min() : p.output_min,
                 std::isnan(p.output_max) ? model.input_max() : p.output_max) {
  n_ = model.states();
  const double z0 = std::isnan(p.operating_gap_m) ? model.operating_gap_m() : p.operating_gap_m;
  const Equilibrium eq = model.equilibrium(z0);
  const auto order = gap_first_order(model);
  const StateSpace lin = to_gap_first(model.linearize(eq.x, eq.u).sys, order);
  xeq_gf_ = Vector(n_);
  for (int k = 0; k < n_; ++k) xeq_gf_(k) = eq.x(order[static_cast<size_t>(k)]);

  const Eigen::Index na = n_ + 1;
  const IntegralAugmented aug = with_integral(lin);
  const Matrix& Aa = aug.A;
  const Matrix& Ba = aug.B;

  if (p.K) {
    if (p.K->rows() != 1 || p.K->cols() != na)
      throw ParameterError("K: must be " + sizes(1, na) + ", got " +
                           sizes(p.K->rows(), p.K->cols()));
    if (!p.K->allFinite()) throw ParameterError("K: must hold finite numbers");
    design_.K = *p.K;
    design_.closed_loop_poles = (Aa - Ba * design_.K).eigenvalues();
  } else {
    if (!std::isfinite(p.R) || p.R <= 0.0) {
      std::ostringstream os;
      os << "R = " << p.R << ": must be a finite number > 0";
      throw ParameterError(os.str());
    }
    const LqrResult r = lqr(Aa, Ba, weight_matrix(p.Q, p.Q_full, na), Matrix::Constant(1, 1, p.R));
    design_.K = r.K;
    design_.closed_loop_poles = r.closed_loop_poles;
  }
  Kx_ = design_.K.leftCols(n_);
  ki_ = design_.K(0, n_);

  if (p.observer_poles.size() != n_ - 1)
    throw ParameterError("observer_poles: must have " + std::to_string(n_ - 1) +
                         " poles (one per unmeasured state), got " +
                         std::to_string(p.observer_poles.size()));
  const ReducedObserverResult obs = reduced_order_observer(lin.A, lin.B, 1, p.observer_poles);
  design_.L = obs.L;
  design_.observer_poles = obs.observer_poles;
  design_.operating_gap_m = z0;
  design_.u_eq = eq.u;
  design_.x_eq = eq.x;

  StateSpace o;
  o.A = obs.M;
  o.B = Matrix(n_ - 1, 2);
  o.B << obs.N, obs.P;
  o.C = Matrix::Identity(n_ - 1, n_ - 1);
  o.D = Matrix::Zero(n_ - 1, 2);
  const StateSpace d = c2d(o, sample_time_s(), Discretization::zoh);
  Phi_ = d.A;
  Gamma_ = d.B;

  z_ = Vector::Zero(n_ - 1);
  ztmp_ = Vector::Zero(n_ - 1);
  xi_ = Vector::Zero(n_);
  in_ = Vector::Zero(2);

  std::vector<std::string> names;
  for (int k = 1; k < n_; ++k)
    names.push_back(estimate_name(model.state_names()[static_cast<size_t>(order[static_cast<size_t>(k)])]));
  names.push_back("error_integral_m_s");
  set_estimate_names(std::move(names));
  reset();
}

void LqrIntegralObserverController::reset() {
  z_.setZero();
  xint_ = 0.0;
  first_ = true;
  last_ = Command{};
  last_.value = std::clamp(design_.u_eq, output_min(), output_max());
  for (double& v : estimates_) v = 0.0;
}

Command LqrIntegralObserverController::step(const Measurement& m, double r) {
  if (!std::isfinite(m.gap_m) || !std::isfinite(r)) {
    Command held = last_;
    held.status = StepStatus::invalid_measurement;
    return held;
  }
  const double ybar = m.gap_m - design_.operating_gap_m;
  const auto nu = static_cast<Eigen::Index>(n_ - 1);
  if (first_) {
    z_.noalias() = -design_.L * ybar;   // x̂_u = z + L ȳ = 0
    first_ = false;
  }
  xi_(0) = ybar;
  xi_.tail(nu).noalias() = design_.L * ybar;
  xi_.tail(nu) += z_;
  const double ubar = -(Kx_.row(0).dot(xi_)) - ki_ * xint_;
  const Command c = finish(design_.u_eq + ubar);

  for (Eigen::Index k = 0; k < nu; ++k) estimates_[static_cast<size_t>(k)] = xi_(k + 1) + xeq_gf_(k + 1);
  estimates_[static_cast<size_t>(nu)] = xint_;

  in_(0) = c.value - design_.u_eq;
  in_(1) = ybar;
  ztmp_.noalias() = Phi_ * z_;
  ztmp_.noalias() += Gamma_ * in_;
  z_.swap(ztmp_);
  xint_ += sample_time_s() * (r - m.gap_m);
  last_ = c;
  return c;
}

}  // namespace maglev::control
