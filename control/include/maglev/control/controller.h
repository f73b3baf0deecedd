// The controller interface of the core: one law per class, the same objects in real-time
// sessions, on the physical rig and in batch runs.
//
// Contract (ruckig-style): sizes and the sample time are fixed at construction; step()
// allocates nothing, does no I/O and reads no clock; internal state (integrators, observers,
// filters) advances exactly once per call, i.e. once per sample. Results carry a status that
// says what went wrong instead of throwing.
#pragma once

#include "maglev/control/metrics.h"
#include "maglev/control/types.h"

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace maglev::control {

// What the rig measures at one sample. Fields a rig does not measure are NaN.
struct Measurement {
  double gap_m = kNaN;
  double current_A = kNaN;   // coil current, where measured (quanser-maglev)
};

enum class StepStatus : std::uint8_t {
  ok = 0,
  saturated = 1,             // the law asked for more than the actuator range; clamped
  invalid_measurement = 2,   // a needed measurement was NaN/inf: previous command held, state kept
};

struct Command {
  double value = 0.0;        // in the preset's input unit, within [output_min, output_max]
  double unsaturated = 0.0;  // what the law asked for before the clamp
  StepStatus status = StepStatus::ok;
  bool saturated() const { return status == StepStatus::saturated; }
};

class Controller {
 public:
  virtual ~Controller() = default;
  Controller(const Controller&) = delete;
  Controller& operator=(const Controller&) = delete;

  // The document's name of the law ("pd", "fl-pi", ...).
  virtual std::string_view type() const = 0;
  // Back to the state at construction (integrators, observers and filters cleared; the next
  // step() initializes them from its measurement).
  virtual void reset() = 0;
  // One sample: measurement at t_k and reference r(t_k) (m) → command held over [t_k, t_k+1).
  virtual Command step(const Measurement& measurement, double reference_m) = 0;

  // The controller's internal estimates for the trace (observer states, integrators...), with
  // names carrying units; fixed at construction, values updated by each step().
  std::span<const std::string> estimate_names() const { return estimate_names_; }
  std::span<const double> estimates() const { return estimates_; }

  double sample_time_s() const { return sample_time_s_; }
  double output_min() const { return output_min_; }
  double output_max() const { return output_max_; }

 protected:
  // Throws ParameterError for a sample time that is not finite and > 0, or limits that are not
  // finite with min < max.
  Controller(double sample_time_s, double output_min, double output_max);
  // Clamps to the output range and sets the status.
  Command finish(double unsaturated) const;
  void set_estimate_names(std::vector<std::string> names);
  std::vector<std::string> estimate_names_;
  std::vector<double> estimates_;   // sized once by set_estimate_names

 private:
  double sample_time_s_;
  double output_min_;
  double output_max_;
};

}  // namespace maglev::control
