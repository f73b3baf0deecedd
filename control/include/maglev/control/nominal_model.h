// Nominal plant models of the three presets (../shared/spec/PLANTS.md): the model that
// model-based controllers and design math use. Each model is the paper's equations in SI with
// documented parameters (name with unit suffix, value, valid range), the right-hand side
// f(x, u), the equilibrium for a given gap and the analytic Jacobians at an operating point.
//
// State order is each paper's own (listed by state_names()); the measured output is the gap.
// For design, controllers use "gap-first" coordinates: the gap, then the other states in the
// model's order (for quanser-maglev (z, i, v), which is the paper's ξ = (z̄, ī, v)).
#pragma once

#include "maglev/control/state_space.h"
#include "maglev/control/types.h"

#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace maglev::control {

// One documented parameter of a preset.
struct ParameterSpec {
  std::string name;         // JSON name, with its unit suffix (e.g. "mass_kg")
  std::string unit;         // SI unit, "1" for dimensionless
  double min = 0.0;         // accepted range (inclusive)
  double max = 0.0;
  std::string description;  // what it is and where it comes from
};

// Equilibrium of the model at a gap: x_eq (model order) and the input u_eq that holds it.
struct Equilibrium {
  Vector x;
  double u = 0.0;
};

// A linearization at an operating point: dx' = A dx + B du, dy = C dx + D du, y = gap.
struct Linearization {
  StateSpace sys;   // continuous; model state order
  Vector x0;
  double u0 = 0.0;
};

class NominalModel {
 public:
  virtual ~NominalModel() = default;

  virtual std::string preset() const = 0;
  virtual int states() const = 0;
  // Names of the states with units, model order, e.g. {"gap_m", "velocity_m_per_s", "coil_current_A"}.
  virtual std::span<const std::string> state_names() const = 0;
  virtual int gap_index() const = 0;
  virtual int velocity_index() const = 0;
  // Index of the coil current in the state, or −1 when the model has none (ecp-730).
  virtual int current_index() const = 0;

  // The input: unit ("1" for a normalized duty, "V") and the actuator's range.
  virtual std::string input_unit() const = 0;
  virtual double input_min() const = 0;
  virtual double input_max() const = 0;
  // The travel of the moving body [gap_min, gap_max] (m) and the paper's sample time (s).
  virtual double gap_min_m() const = 0;
  virtual double gap_max_m() const = 0;
  virtual double default_sample_time_s() const = 0;
  // The paper's operating point (gap, m) for linear designs.
  virtual double operating_gap_m() const = 0;

  // Right-hand side dx = f(x, u); x and dx have states() entries. No allocation.
  virtual void rhs(const double* x, double u, double* dx) const = 0;

  // Equilibrium at a gap. Throws ParameterError when the gap is outside the travel or no input
  // in the actuator's range holds it (the message names gap_m, the value and the range).
  virtual Equilibrium equilibrium(double gap_m) const = 0;
  // The same without allocating or throwing, for use inside a controller's step(): writes
  // states() entries to x and the input to u; returns false (and writes nothing) when the gap
  // is outside the travel or not finite. The input is not checked against the actuator range.
  virtual bool equilibrium_at(double gap_m, double* x, double& u) const noexcept = 0;

  // Analytic Jacobians at (x, u): A = ∂f/∂x, B = ∂f/∂u, C = e_gapᵀ, D = 0.
  virtual Linearization linearize(const Vector& x, double u) const = 0;
  Linearization linearize_at_gap(double gap_m) const {
    const Equilibrium eq = equilibrium(gap_m);
    return linearize(eq.x, eq.u);
  }

  // The documented parameters, their current values, and change by name. set() throws
  // ParameterError for an unknown name (listing the known ones) or a value out of range.
  virtual std::span<const ParameterSpec> parameter_specs() const = 0;
  virtual double get(std::string_view name) const = 0;
  virtual void set(std::string_view name, double value) = 0;

  virtual std::unique_ptr<NominalModel> clone() const = 0;
};

// Permutation to gap-first coordinates: order[k] is the model index of design coordinate k.
std::vector<int> gap_first_order(const NominalModel& model);
// Re-orders a model-order system into gap-first coordinates (A, B, C permuted).
StateSpace to_gap_first(const StateSpace& sys, const std::vector<int>& order);

// ---- cauca-lowcost (seed 000): attractive electromagnet, steel ball, Arduino PWM ----------
// x = (y, v, i), u ∈ [0, 1] normalized duty.
//   y' = v
//   v' = g − (β/m) v − c i²/(m y²)
//   i' = (G(u) − R i − 2c v i / y²) / L(y),  L(y) = L1 + 2c/y,  G(u) = Ga·max(0, u − u0)
struct CaucaLowcostParams {
  double mass_kg = 0.0282;
  double gravity_m_s2 = 9.81;
  double damping_N_s_m = 3.749e-6;             // β
  double inductance_L1_H = 0.456;              // L1
  double resistance_Ohm = 11.3;                // R
  double force_constant_N_m2_A2 = 1.2523e-4;   // c = m g y²/i² at the paper's equilibrium (5 mm, 0.235 A)
  double amplifier_gain_V = 11.78;             // Ga
  double amplifier_dead_zone = 0.0692;         // u0 (normalized duty)
  double gap_min_m = 0.001;
  double gap_max_m = 0.008;
  double operating_gap_m = 0.005;
};
std::unique_ptr<NominalModel> make_cauca_lowcost(const CaucaLowcostParams& p = {});

// ---- ecp-730 (seed 001): repulsive magnet on a glass rod --------------------------------
// x = (y, v), u ∈ [−3.5, 3.5] V.   y' = v,  v' = −c1 v − g + u / (m b (y + a)⁴)
// (dry friction is a property of the true plant, not of this nominal model).
struct Ecp730Params {
  double mass_kg = 0.14099;
  double gravity_m_s2 = 9.81;
  double a_m = 0.0717184;
  double b_V_N_m4 = 16163.0;
  double c1_per_s = 8.563;
  double input_limit_V = 3.5;
  double gap_min_m = 0.0;
  double gap_max_m = 0.10;
  double operating_gap_m = 0.02;
};
std::unique_ptr<NominalModel> make_ecp_730(const Ecp730Params& p = {});

// ---- quanser-maglev (seed 002) --------------------------------------------------------------
// x = (i, z, v), u ∈ [0, 20] V.   i' = (u − R i)/Lc,  z' = v,  v' = g − (Km/(2m)) (i/z)²
struct QuanserMaglevParams {
  double resistance_Ohm = 9.72;
  double inductance_H = 0.41;
  double mass_kg = 0.068;
  double Km_N_m2_A2 = 8.5e-5;
  double gravity_m_s2 = 9.79;
  double input_max_V = 20.0;
  double gap_min_m = 0.001;    // not in the paper: the magnet face, kept off the singular z = 0
  double gap_max_m = 0.014;    // not in the paper: the ball's post below the magnet
  double operating_gap_m = 0.009;
};
std::unique_ptr<NominalModel> make_quanser_maglev(const QuanserMaglevParams& p = {});

// The preset names, and a model by name (throws ParameterError naming the accepted ones).
std::span<const std::string> preset_names();
std::unique_ptr<NominalModel> make_nominal_model(std::string_view preset);

}  // namespace maglev::control
