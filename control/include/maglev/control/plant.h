// The Plant interface: what the Loop drives. A simulated rig (sim/), the physical rig
// (hardware/) and the fixed-step nominal plant below all implement it.
#pragma once

#include "maglev/control/controller.h"
#include "maglev/control/nominal_model.h"

#include <span>
#include <string>

namespace maglev::control {

struct PlantEvents {
  long contact_events = 0;   // the moving body met a travel limit
  long slip_events = 0;      // stuck → sliding transitions of dry friction
};

class Plant {
 public:
  virtual ~Plant() = default;
  // Names of the true states (model order, with units); empty when the state is not known
  // (a physical rig).
  virtual std::span<const std::string> state_names() const = 0;
  // Index of the gap in the true state (−1 when unknown).
  virtual int gap_index() const = 0;
  virtual double sample_time_s() const = 0;
  // Begins a run at t = 0 and returns the first measurement.
  virtual Measurement start() = 0;
  // What the plant will apply for `command`: a physical rig clamps it to its own range and rate
  // limit, and sets *limited when it did. The Loop records this value (and counts the clamp as
  // saturation) and then applies it. The simulated plants apply what they are given.
  virtual double limit_command(double command, bool* limited) {
    *limited = false;
    return command;
  }
  // Holds `command` (input unit) for one sample and returns the measurement at the next sample.
  virtual Measurement apply(double command) = 0;
  // The true state at the current sample; empty when unknown.
  virtual std::span<const double> true_state() const = 0;
  virtual PlantEvents events() const { return {}; }
};

// The nominal model integrated with classic fixed-step RK4 (substeps per sample), the command
// held over the sample. Travel limits are hard, inelastic stops: the gap is clamped to
// [gap_min, gap_max] and an outward velocity is zeroed; each arrival at a stop counts one
// contact event. Measurements are exact (no noise): the gap, and the coil current where the
// model has one. This is the reference plant of the core's tests; the SUNDIALS twin is sim/.
class NominalPlant final : public Plant {
 public:
  // initial_state: model order (states() entries). Throws ParameterError for a wrong size,
  // non-finite values, a gap outside the travel, sample_time_s ≤ 0 or substeps < 1.
  NominalPlant(std::unique_ptr<NominalModel> model, Vector initial_state, double sample_time_s,
               int substeps = 10);
  std::span<const std::string> state_names() const override { return model_->state_names(); }
  int gap_index() const override { return model_->gap_index(); }
  double sample_time_s() const override { return Ts_; }
  Measurement start() override;
  Measurement apply(double command) override;
  std::span<const double> true_state() const override { return {x_.data(), static_cast<size_t>(x_.size())}; }
  PlantEvents events() const override { return events_; }
  const NominalModel& model() const { return *model_; }

 private:
  Measurement measure() const;
  void enforce_travel();
  std::unique_ptr<NominalModel> model_;
  Vector x0_, x_, k1_, k2_, k3_, k4_, tmp_;
  double Ts_;
  int substeps_;
  bool at_stop_ = false;
  PlantEvents events_{};
};

}  // namespace maglev::control
