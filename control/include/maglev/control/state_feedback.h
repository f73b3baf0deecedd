// State feedback on measured states: CREM of seed 002, for any preset.
//   Measured: the gap, and the coil current where the model has one (Measurement::current_A
//   must then be finite). The velocity comes from the gap through s/(τ·s + 1) (Tustin;
//   the raw one-sample difference when τ = 0).
//   Gap-first deviation coordinates as in lqr_integral_observer.h; K from lqr(A, B, Q, R) on the
//   linearization at operating_gap_m, or given.
//   reference_form = equilibrium (default, form (b)): x_r = equilibrium(r), u = u_r − K·(x − x_r)
//   reference_form = error (form (a)): u = u_eq − K·(x − x_eq − (r − z_eq)·e_gap), i.e. the
//     reference enters through the position error only.
#pragma once

#include "maglev/control/controller.h"
#include "maglev/control/nominal_model.h"

#include <optional>

namespace maglev::control {

enum class ReferenceForm : std::uint8_t { equilibrium, error };

struct StateFeedbackParams {
  double operating_gap_m = kNaN;     // NaN: the model's operating point
  Vector Q;                          // n diagonal weights, gap-first order
  Matrix Q_full;                     // n×n, used when non-empty
  double R = 1.0;
  std::optional<Matrix> K;           // 1×n gain (gap-first order): skip the design
  double velocity_filter_tau_s = 0.004;
  ReferenceForm reference_form = ReferenceForm::equilibrium;
  double output_min = kNaN, output_max = kNaN;   // NaN: the model's input range
  double sample_time_s = 1e-3;
};

struct StateFeedbackDesign {
  Matrix K;                          // 1×n, gap-first order
  ComplexVector closed_loop_poles;   // eig(A − B K) of the linearization
  double operating_gap_m = 0.0, u_eq = 0.0;
  Vector x_eq;                       // model order
};

class StateFeedbackController final : public Controller {
 public:
  StateFeedbackController(const NominalModel& model, const StateFeedbackParams& p);
  std::string_view type() const override { return "state-feedback"; }
  void reset() override;
  Command step(const Measurement& m, double reference_m) override;
  const StateFeedbackDesign& design() const { return design_; }

 private:
  std::unique_ptr<NominalModel> model_;
  StateFeedbackParams p_;
  StateFeedbackDesign design_;
  std::vector<int> order_;
  int n_ = 0, gap_ = 0, vel_ = 0, cur_ = -1;   // model indices
  Vector x_, xr_;                              // model order, preallocated
  double filt_a_ = 0.0, filt_b_ = 0.0;
  double v_ = 0.0, prev_y_ = 0.0;
  bool first_ = true;
  Command last_{};
};

}  // namespace maglev::control
