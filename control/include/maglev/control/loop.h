// The one loop of the lab: at each sample read the plant's measurement, compute the
// controller's command, hold it for one sample, record the sample. The same Loop runs a
// real-time session (the caller paces step()), the physical rig (the plant paces apply()) and
// batch runs (run()).
#pragma once

#include "maglev/control/controller.h"
#include "maglev/control/metrics.h"
#include "maglev/control/plant.h"
#include "maglev/control/reference.h"
#include "maglev/control/trace.h"

#include <cstddef>
#include <cstdint>
#include <iosfwd>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace maglev::control {

class Loop {
 public:
  // The controller's sample time must equal the plant's (within 1e-12 relative);
  // duration_s > 0 gives round(duration_s / Ts) samples. Throws ParameterError otherwise.
  // The loop keeps references to plant, controller and reference: they must outlive it.
  Loop(Plant& plant, Controller& controller, const Reference& reference, double duration_s);

  // Reserves the whole trace (a row per sample) once; start() does it too. A server reserves a
  // session's trace as soon as it admits it, before the plant is started.
  void reserve();
  // Starts the plant, resets the controller, and reserves the whole trace.
  void start();
  // One sample: the controller's command, limited by the plant (Plant::limit_command), is
  // recorded with the sample (saturated when the controller or the plant limited it) and held
  // for one sample. Returns false (and does nothing) once every sample has been taken.
  bool step();
  // start() and step() to the end.
  void run();
  // Records a sample another loop took: a rig station's, whose rows reach the lab server over
  // the network (docs/rig-station.md). `row` holds trace().column_names() in order. The plant
  // is neither started nor driven; the loop only counts the sample. Returns false (and records
  // nothing) once every sample has been taken; throws ParameterError for a row of another width.
  bool record(std::span<const double> row);

  // Swaps the reference from the next sample on (a live change); the caller keeps it alive.
  void set_reference(const Reference& reference) { reference_ = &reference; }
  // Swaps the controller from the next sample on (a live change of its parameters). The new
  // controller must have the same sample time and the same estimate columns (same law); it
  // starts from its constructed state. Throws ParameterError otherwise. The caller keeps it alive.
  void set_controller(Controller& controller);
  const Reference& reference() const { return *reference_; }
  const Controller& controller() const { return *controller_; }

  long samples_done() const { return k_; }
  long samples_total() const { return samples_; }
  double sample_time_s() const { return Ts_; }
  const Trace& trace() const { return trace_; }
  // Frees the recorded trace once nothing reads it any more (a server session that has ended
  // and stored it). Not to be stepped afterwards.
  void release_trace() noexcept { trace_.release_storage(); }
  // Metrics of the recorded trace, with the plant's event counts.
  Metrics metrics(const MetricsOptions& options = {}) const;

 private:
  Plant& plant_;
  Controller* controller_;
  const Reference* reference_;
  double Ts_;
  long samples_;
  long k_ = 0;
  bool started_ = false;
  bool reserved_ = false;
  Measurement meas_{};
  Trace trace_;
  std::vector<double> row_;
  std::vector<int> state_cols_;   // plant state indices recorded beyond the gap
};

}  // namespace maglev::control
