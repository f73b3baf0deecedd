// LQR with integral action and a reduced-order observer: CORi of seed 002, for any preset.
//
// Design (at construction, on the controller's nominal model linearized at operating_gap_m):
//   gap-first deviation coordinates ξ = (z̄, x̄_u) (for quanser-maglev ξ = (z̄, ī, v)),
//   augmented ξa = (ξ, x_i), x_i' = z_d − z̄ = r − y, so Aa = [A 0; −C 0], Ba = [B; 0],
//   K = lqr(Aa, Ba, Q, R) (or a given K), u = u_eq − K·ξa clamped to the actuator range.
//   Only the gap is measured; x̄_u comes from the reduced-order observer of eq. 23–25
//   (z' = M z + N ū + P ȳ, x̂_u = z + L ȳ) with poles observer_poles, discretized by zero-order
//   hold, driven by the applied (clamped) ū. The integral advances by forward Euler.
// The first step after reset() starts the observer at x̂_u = 0 (the equilibrium).
#pragma once

#include "maglev/control/controller.h"
#include "maglev/control/nominal_model.h"

#include <optional>

namespace maglev::control {

struct LqrIntegralObserverParams {
  double operating_gap_m = kNaN;          // NaN: the model's operating point
  Vector Q;                               // n + 1 diagonal weights, or use Q_full
  Matrix Q_full;                          // (n + 1)×(n + 1), used when non-empty
  double R = 1.0;
  ComplexVector observer_poles;           // n − 1 poles
  std::optional<Matrix> K;                // 1×(n + 1): skip the LQR design and use this gain
  double output_min = kNaN, output_max = kNaN;   // NaN: the model's input range
  double sample_time_s = 1e-3;
};

// What the design produced (for the CLI and the front end).
struct IntegralObserverDesign {
  Matrix K;                               // 1×(n+1), on ξa
  ComplexVector closed_loop_poles;        // eig(Aa − Ba K)
  Matrix L;                               // (n−1)×1
  ComplexVector observer_poles;           // eig(M)
  double operating_gap_m = 0.0, u_eq = 0.0;
  Vector x_eq;                            // model order
};

class LqrIntegralObserverController final : public Controller {
 public:
  // Throws ParameterError (bad sizes or values, naming the field) or DesignError (no solution).
  LqrIntegralObserverController(const NominalModel& model, const LqrIntegralObserverParams& p);
  std::string_view type() const override { return "lqr-integral-observer"; }
  void reset() override;
  Command step(const Measurement& m, double reference_m) override;
  const IntegralObserverDesign& design() const { return design_; }

 private:
  IntegralObserverDesign design_;
  int n_ = 0;
  Vector xeq_gf_;     // equilibrium in gap-first order
  Matrix Kx_;         // 1×n part of K on ξ
  double ki_ = 0.0;   // part of K on x_i
  Matrix Phi_, Gamma_;  // observer, (n−1)×(n−1) and (n−1)×2 for (ū, ȳ)
  Vector z_, ztmp_, xi_, in_;
  double xint_ = 0.0;
  bool first_ = true;
  Command last_{};
};

// Estimate column name for a state name: gap_m → gap_estimate_m, coil_current_A →
// current_estimate_A, velocity_m_per_s → velocity_estimate_m_per_s.
std::string estimate_name(const std::string& state_name);

}  // namespace maglev::control
