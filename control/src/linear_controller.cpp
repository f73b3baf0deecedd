// Transfer-function and state-space controllers entered by a student.
#include "maglev/control/linear_controller.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace maglev::control {
namespace {
std::string num(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}
}  // namespace

LinearController::LinearController(const TransferFunction& tf, const LinearControllerParams& p)
    : Controller(p.sample_time_s, p.output_min, p.output_max), type_("transfer-function"), p_(p) {
  tf.validate();
  if (p.input != LinearInput::error)
    throw ParameterError("input: a transfer-function controller acts on the error only");
  init(tf2ss(tf));
}

LinearController::LinearController(const StateSpace& sys, const LinearControllerParams& p)
    : Controller(p.sample_time_s, p.output_min, p.output_max), type_("state-space"), p_(p) {
  sys.validate();
  const int want = p.input == LinearInput::error ? 1 : 2;
  if (sys.inputs() != want)
    throw ParameterError("B: a state-space controller with input " +
                         std::string(p.input == LinearInput::error ? "error" : "reference-and-measurement") +
                         " must have " + std::to_string(want) + " input column(s), got " +
                         std::to_string(sys.inputs()));
  if (sys.outputs() != 1)
    throw ParameterError("C: a controller has one output (one row of C and D), got " +
                         std::to_string(sys.outputs()));
  init(sys);
}

void LinearController::init(const StateSpace& sys) {
  if (!std::isfinite(p_.offset)) throw ParameterError("offset: must be a finite number");
  if (!std::isfinite(p_.error_scale) || p_.error_scale <= 0.0)
    throw ParameterError("error_scale = " + num(p_.error_scale) + ": must be a finite number > 0");
  if (sys.is_discrete()) {
    if (std::abs(sys.dt - sample_time_s()) > 1e-12 * sample_time_s())
      throw ParameterError("dt = " + num(sys.dt) + ": a discrete controller must have the loop's sample time " +
                           num(sample_time_s()) + " s");
    d_ = sys;
  } else if (sys.states() == 0) {
    d_ = sys;
    d_.dt = sample_time_s();
  } else {
    d_ = c2d(sys, sample_time_s(), p_.method);
  }
  x_ = Vector::Zero(d_.states());
  xnext_ = Vector::Zero(d_.states());
  w_ = Vector::Zero(d_.inputs());
  std::vector<std::string> names;
  for (int k = 0; k < d_.states(); ++k) names.push_back("controller_state_" + std::to_string(k));
  set_estimate_names(std::move(names));
  reset();
}

void LinearController::reset() {
  x_.setZero();
  last_ = Command{};
  last_.value = std::clamp(p_.offset, output_min(), output_max());
  for (double& v : estimates_) v = 0.0;
}

Command LinearController::step(const Measurement& m, double r) {
  if (!std::isfinite(m.gap_m) || !std::isfinite(r)) {
    Command held = last_;
    held.status = StepStatus::invalid_measurement;
    return held;
  }
  if (p_.input == LinearInput::error) {
    w_(0) = p_.error_scale * (r - m.gap_m);
  } else {
    w_(0) = p_.error_scale * r;
    w_(1) = p_.error_scale * m.gap_m;
  }
  const double u = p_.offset + d_.C.row(0).dot(x_) + d_.D.row(0).dot(w_);
  const Command c = finish(u);
  for (Eigen::Index k = 0; k < x_.size(); ++k) estimates_[static_cast<size_t>(k)] = x_(k);
  xnext_.noalias() = d_.A * x_;
  xnext_.noalias() += d_.B * w_;
  x_.swap(xnext_);
  last_ = c;
  return c;
}

}  // namespace maglev::control
