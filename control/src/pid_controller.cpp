// PD/PID of seed 000 (see pid_controller.h for the discrete equations).
#include "maglev/control/pid_controller.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace maglev::control {
namespace {
void require(bool ok, const char* field, double value, const char* accepted) {
  if (ok) return;
  std::ostringstream os;
  os << field << " = " << value << ": " << accepted;
  throw ParameterError(os.str());
}
}  // namespace

PidController::PidController(const PidParams& p, std::string_view type)
    : Controller(p.sample_time_s, p.output_min, p.output_max), p_(p), type_(type) {
  require(std::isfinite(p.Kp), "Kp", p.Kp, "must be a finite number");
  require(p.Ti_s > 0.0 && !std::isnan(p.Ti_s), "Ti_s", p.Ti_s, "must be > 0 (or absent for no integral)");
  require(std::isfinite(p.Td_s) && p.Td_s >= 0.0, "Td_s", p.Td_s, "must be a finite number >= 0");
  require(std::isfinite(p.offset), "offset", p.offset, "must be a finite number");
  require(std::isfinite(p.error_scale) && p.error_scale > 0.0, "error_scale", p.error_scale,
          "must be a finite number > 0");
  require(std::isfinite(p.derivative_filter_s) && p.derivative_filter_s >= 0.0,
          "derivative_filter_s", p.derivative_filter_s, "must be a finite number >= 0");
  require(std::isfinite(p.tracking_time_s) && p.tracking_time_s >= 0.0, "tracking_time_s",
          p.tracking_time_s, "must be a finite number >= 0");
  if (type_ != "pd" && type_ != "pid")
    throw ParameterError("type = " + type_ + ": must be pd or pid");
  if (type_ == "pd" && std::isfinite(p.Ti_s))
    throw ParameterError("Ti_s: a pd controller has no integral action (use type pid)");
  set_estimate_names({"error_derivative_m_per_s", "error_integral_m_s"});
  reset();
}

void PidController::reset() {
  first_ = true;
  prev_x_ = 0.0;
  d_ = 0.0;
  integral_ = 0.0;
  last_ = Command{};
  last_.value = std::clamp(p_.offset, output_min(), output_max());
  estimates_[0] = 0.0;
  estimates_[1] = 0.0;
}

Command PidController::step(const Measurement& m, double reference_m) {
  if (!std::isfinite(m.gap_m) || !std::isfinite(reference_m)) {
    Command held = last_;
    held.status = StepStatus::invalid_measurement;
    return held;
  }
  const double Ts = sample_time_s();
  const double e = p_.error_scale * (reference_m - m.gap_m);
  const double x = (p_.derivative_on == DerivativeOn::error) ? e : -p_.error_scale * m.gap_m;
  if (first_) {
    prev_x_ = x;
    d_ = 0.0;
    first_ = false;
  } else {
    const double Tf = p_.derivative_filter_s;
    d_ = (Tf * d_ + (x - prev_x_)) / (Tf + Ts);
    prev_x_ = x;
  }
  const double unsat = p_.offset + p_.Kp * (e + integral_ + p_.Td_s * d_);
  Command c = finish(unsat);
  // In SI for the trace, as used by this sample: de/dt (m/s) and ∫e dt (m·s).
  estimates_[0] = d_ / p_.error_scale;
  estimates_[1] = std::isfinite(p_.Ti_s) ? integral_ * p_.Ti_s / p_.error_scale : 0.0;

  if (std::isfinite(p_.Ti_s)) {
    double dI = (Ts / p_.Ti_s) * e;
    switch (p_.anti_windup) {
      case AntiWindup::none:
        break;
      case AntiWindup::clamping:
        // Freeze while saturated if integrating would push the output further out.
        if (c.saturated() && (p_.Kp * dI) * (unsat - c.value) > 0.0) dI = 0.0;
        break;
      case AntiWindup::back_calculation: {
        const double Tt = p_.tracking_time_s > 0.0 ? p_.tracking_time_s : p_.Ti_s;
        if (p_.Kp != 0.0) dI += (Ts / Tt) * (c.value - unsat) / p_.Kp;
        break;
      }
    }
    integral_ += dI;
  }
  last_ = c;
  return c;
}

}  // namespace maglev::control
