// PD and PID in the form of seed 000 (the "academic" form with an offset and a normalized,
// saturated output):
//     e = s·(r − y)                       s = error_scale (100 for gains per cm, as the paper)
//     u = clamp(offset + Kp·(e + I + Td·D), output_min, output_max)
//     I[k+1] = I[k] + (Ts/Ti)·e[k]        (none when Ti_s is +infinity, i.e. "pd")
//     D = de/dt (derivative on error) or −s·dy/dt (on measurement, no kick on setpoint steps),
//         the raw one-sample difference (x[k] − x[k−1])/Ts when derivative_filter_s = 0, or
//         through the first-order filter 1/(Tf·s + 1) discretized by backward Euler:
//         D[k] = (Tf·D[k−1] + x[k] − x[k−1]) / (Tf + Ts).
// The first sample after reset() has D = 0 (no previous value).
// Anti-windup: none; clamping (the integrator does not move while the output is saturated
// and the error would drive it further); back-calculation (I += (Ts/Tt)·(u − u_unsat)/Kp).
#pragma once

#include "maglev/control/controller.h"

#include <limits>

namespace maglev::control {

enum class DerivativeOn : std::uint8_t { error, measurement };
enum class AntiWindup : std::uint8_t { none, clamping, back_calculation };

struct PidParams {
  double Kp = 0.0;             // per unit of the scaled error (per cm when error_scale = 100)
  double Ti_s = std::numeric_limits<double>::infinity();  // integral time; +inf = no integral
  double Td_s = 0.0;           // derivative time
  double offset = 0.0;         // u0, in the input unit
  double error_scale = 1.0;    // 1 for SI (per m), 100 (per cm), 1000 (per mm)
  DerivativeOn derivative_on = DerivativeOn::error;
  double derivative_filter_s = 0.0;   // Tf ≥ 0
  AntiWindup anti_windup = AntiWindup::clamping;
  double tracking_time_s = 0.0;       // Tt for back-calculation; 0 means Ti_s
  double output_min = 0.0;
  double output_max = 1.0;
  double sample_time_s = 1e-3;
};

class PidController final : public Controller {
 public:
  // type is "pd" or "pid" (a "pd" requires Ti_s = +inf). Throws ParameterError naming the field.
  PidController(const PidParams& p, std::string_view type = "pid");
  std::string_view type() const override { return type_; }
  void reset() override;
  Command step(const Measurement& m, double reference_m) override;
  const PidParams& params() const { return p_; }

 private:
  PidParams p_;
  std::string type_;
  bool first_ = true;
  double prev_x_ = 0.0;     // previous value of the differentiated signal
  double d_ = 0.0;          // derivative (filtered)
  double integral_ = 0.0;   // I, in units of the scaled error
  Command last_{};
};

}  // namespace maglev::control
