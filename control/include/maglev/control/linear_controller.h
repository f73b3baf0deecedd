// Linear controllers entered by a student: a transfer function or a state-space system, either
// continuous (discretized at construction by Tustin or zero-order hold) or discrete at the
// loop's sample time. Runs as x[k+1] = Ad x + Bd w, u = offset + Cd x + Dd w with
//   input = error:                      w = s·(r − y)        (one input)
//   input = reference-and-measurement:  w = (s·r, s·y)       (two inputs, state-space only)
// s = error_scale (1 for SI; 100 when the design used cm; 1000 for mm). The output is clamped.
#pragma once

#include "maglev/control/controller.h"
#include "maglev/control/discretize.h"
#include "maglev/control/state_space.h"
#include "maglev/control/transfer_function.h"

namespace maglev::control {

enum class LinearInput : std::uint8_t { error, reference_and_measurement };

struct LinearControllerParams {
  double offset = 0.0;
  double error_scale = 1.0;
  LinearInput input = LinearInput::error;
  Discretization method = Discretization::tustin;   // for a continuous system
  double output_min = 0.0, output_max = 1.0;
  double sample_time_s = 1e-3;
};

class LinearController final : public Controller {
 public:
  // From a transfer function (continuous when tf.dt == 0; a discrete tf must have
  // tf.dt == sample_time_s). Throws ParameterError / DesignError naming what is wrong.
  LinearController(const TransferFunction& tf, const LinearControllerParams& p);
  // From a state-space system (same rules for dt). Input count must match p.input.
  LinearController(const StateSpace& sys, const LinearControllerParams& p);
  std::string_view type() const override { return type_; }
  void reset() override;
  Command step(const Measurement& m, double reference_m) override;
  const StateSpace& discrete_system() const { return d_; }

 private:
  void init(const StateSpace& sys);
  std::string type_;
  LinearControllerParams p_;
  StateSpace d_;
  Vector x_, xnext_, w_;
  Command last_{};
};

}  // namespace maglev::control
