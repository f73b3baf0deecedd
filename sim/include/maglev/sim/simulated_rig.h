// The simulated twin of a rig: a control::Plant that integrates the true nonlinear model of a
// preset (../shared/spec/PLANTS.md) with SUNDIALS ARKODE between samples, the command held
// (zero-order hold), with the rig's non-idealities:
//   - travel limits as root-found events: the body bounces with a coefficient of restitution and
//     comes to rest against the stop when the rebound is slow; each arrival is a contact event.
//     While resting, the gap and velocity are frozen (the coil current still evolves) until the
//     net force pulls the body away (another root). The gap never leaves [gap_min, gap_max].
//   - Karnopp dry friction with stiction (ecp-730): stuck while |net other force| ≤ F_s, sliding
//     against F_c otherwise; each stuck → sliding transition is a slip event.
//   - the actuator's saturation (and cauca-lowcost's amplifier map, part of the model), seeded
//     white sensor noise and quantization of the measured gap, noise on the measured current.
// See sim/src/simulated_rig.cpp for the integrator and why it was chosen.
#pragma once

#include "maglev/config/experiment.h"
#include "maglev/control/nominal_model.h"
#include "maglev/control/plant.h"

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace maglev::sim {

// The simulated rig's parameters beyond the nominal model (names as in plant.parameters).
struct NonIdealities {
  double noise_std_m = 0.0;            // white Gaussian noise on the measured gap (m)
  double quantization_m = 0.0;         // measured gap rounded to this step (m); 0 = none
  double current_noise_std_A = 0.0;    // white Gaussian noise on the measured current (A)
  double restitution = 0.5;            // coefficient of restitution at the stops, [0, 1)
  double static_friction_ratio = 0.0;  // F_s / (m g)
  double coulomb_friction_ratio = 0.0; // F_c / (m g), ≤ static
  double stick_velocity_m_s = 1e-5;    // break-away velocity when a stuck body starts to slide
};

// The preset's defaults (PLANTS.md): ecp-730 has 80 µm quantization and F_s = 0.20 m g,
// F_c = 0.10 m g; the others have none.
NonIdealities default_nonidealities(const std::string& preset);
// The plant.parameters names these take, with ranges, for the experiment parser.
std::vector<config::ExtraParameter> nonideality_parameters(const std::string& preset);
config::ParseOptions parse_options();

struct IntegratorOptions {
  enum class Method { rk4_fixed, erk_adaptive };
  Method method = Method::rk4_fixed;
  int steps_per_sample = 1;     // rk4_fixed: fixed steps per sample, at least
  double max_step_s = 1e-3;     // rk4_fixed: and no step longer than this (3 ms → 3 steps)
  double rtol = 1e-6;           // erk_adaptive: ARKODE's default 4th-order ERK, these tolerances
  double atol = 1e-9;
  // Speed-ups that leave every rk4_fixed result bit-identical (simulated_rig.cpp explains them;
  // with erk_adaptive the step-size history may differ after a sample redone with rootfinding);
  // off only to measure or to test them against the plain integration.
  bool root_free_first = true;       // integrate each sample without rootfinding, redo if a root may lie in it
  bool small_vector_kernels = true;  // ARKODE's per-step N_Vector operations by small-vector kernels
};

class SimulatedRig final : public control::Plant {
 public:
  // true_model: the true plant's model (parameters already varied); x0 in model order, gap
  // within the travel. Throws control::ParameterError for bad arguments and std::runtime_error
  // naming the SUNDIALS call that failed.
  SimulatedRig(std::unique_ptr<control::NominalModel> true_model, const NonIdealities& ni,
               const control::Vector& x0, double sample_time_s, std::uint64_t seed,
               const IntegratorOptions& options = {});
  ~SimulatedRig() override;
  SimulatedRig(const SimulatedRig&) = delete;
  SimulatedRig& operator=(const SimulatedRig&) = delete;

  std::span<const std::string> state_names() const override { return model_->state_names(); }
  int gap_index() const override { return model_->gap_index(); }
  double sample_time_s() const override { return Ts_; }
  control::Measurement start() override;
  control::Measurement apply(double command) override;
  std::span<const double> true_state() const override;
  control::PlantEvents events() const override { return events_; }

  const control::NominalModel& model() const { return *model_; }
  // Right-hand side evaluations of the integration so far (both of its ARKODE integrators,
  // including a root-free attempt at a sample that was then integrated again with rootfinding;
  // not the constructor's warm-up step).
  long rhs_evaluations() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::unique_ptr<control::NominalModel> model_;
  double Ts_;
  control::PlantEvents events_{};
};

// Builds the simulated rig of a parsed experiment: the true model with plant.parameters and the
// seeded plant.variations applied, the non-idealities, the initial state, the seed.
std::unique_ptr<SimulatedRig> make_simulated_rig(const config::Experiment& experiment,
                                                 const IntegratorOptions& options = {});

}  // namespace maglev::sim
