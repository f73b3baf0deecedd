// The design views of an experiment's controller (POST /api/design, docs/controllers.md
// "Design views"): the loop gain's Bode plot with its margins, the closed loop's poles and
// zeros (continuous and discrete), the linear model's prediction of the run, and a root locus
// over one gain. All from the core's design math on the controller's nominal model linearized
// at the law's operating point.
#pragma once

#include "maglev/control/state_space.h"
#include "maglev/control/transfer_function.h"

#include <nlohmann/json.hpp>

#include <limits>
#include <optional>
#include <string>

namespace maglev::control {
class Controller;
class NominalModel;
}  // namespace maglev::control

namespace maglev::config {

struct Experiment;   // experiment.h

// A law's linear model around its operating point.
//  Continuous (when the law has one): the loop gain L(s) broken at the plant input, with
//  negative feedback (the closed loop's characteristic polynomial is den + num), and the
//  closed loop from the reference to the gap, T(s).
//  Discrete: the loop as it runs, the zero-order-hold plant with the law's discrete form at
//  the sample time: the closed loop with inputs (r − g0, d, 1) and outputs (gap − g0, v), where
//  d is a constant input offset (a PD's offset minus the equilibrium input), 1 a constant input
//  of the law (a two-input student system sees s·g0 on both inputs), and the applied input is
//  u_eq + d + v; and the loop gain broken at the plant input.
struct LinearLoop {
  std::string law;                    // the controller type
  std::string model;                  // what the linear model assumes, for the page
  std::string input_unit;             // unit of u ("" when u is not the plant's input: FL's v)
  double operating_gap_m = 0.0;
  double u_eq = 0.0;
  double bias = 0.0;                  // d
  std::optional<control::TransferFunction> loop_c;     // L(s)
  std::optional<control::TransferFunction> closed_c;   // T(s)
  std::string no_continuous;          // why loop_c is absent
  control::StateSpace closed_d;       // 3 inputs, 2 outputs, dt = the sample time
  control::StateSpace loop_d;         // SISO
  control::ComplexVector observer_poles;   // continuous, listed beside the loop's
};

// The linear loop of a parsed controller. `controller` is its expanded document (every parameter
// explicit). Laws without an operating point of their own (PD, PID, transfer function, state
// space, feedback linearization) are linearized where they settle for the reference at t = 0,
// `first_reference_m` (for a PD, the gap where offset + Kp·s·(r − g) holds the ball: it has a
// steady-state error), or at `pinned_gap_m` when that is finite (a root locus keeps the plant
// where the nominal law has it). Throws control::DesignError for a law without a linear design
// (open loop), naming it, and control::ParameterError for an operating point without equilibrium.
LinearLoop linear_loop(const control::Controller& law, const nlohmann::json& controller,
                       const control::NominalModel& model, double sample_time_s, double first_reference_m,
                       double pinned_gap_m = std::numeric_limits<double>::quiet_NaN());

// The transfer function of a SISO system with its relative degree exact: numerator
// coefficients that vanish because C·A^k·B = 0 are exactly zero (so no spurious zeros).
control::TransferFunction exact_tf(const control::StateSpace& sys);

// Every view of the experiment's controller. `options` (may be null) is
//   {"locus": {"parameter": "Kp" | "loop_gain" | "Q[0]" | ..., "from": x, "to": y, "points": n},
//    "bode_points": n}
// Throws ConfigError naming the option (paths "locus.parameter", ...) for bad options, and
// for a law without a linear design (path "controller.type").
nlohmann::json design_views(const Experiment& experiment, const nlohmann::json& options);

}  // namespace maglev::config
