// The one loop of the lab: at each sample read the plant's measurement, compute the
// controller's command, hold it for one sample, record the sample. The same Loop runs a
// real-time session (the caller paces step()), the physical rig (the plant paces apply()) and
// batch runs (run()).
#pragma once

#include "maglev/control/controller.h"
#include "maglev/control/metrics.h"
#include "maglev/control/plant.h"
#include "maglev/control/reference.h"

#include <cstddef>
#include <cstdint>
#include <iosfwd>
#include <memory>
#include <span>
#include <string>
#include <vector>

namespace maglev::control {

// A recorded run, one row per sample, stored by column. Columns, in order:
//   t_s, reference_m, gap_m (true; measured where the plant does not know it), measured_gap_m,
//   command, saturated (0/1), the plant's other true states (named with units), then the
//   controller's estimates (named with units).
//
// The columns live in one block (column k at k * capacity). A block of a destroyed trace goes
// back to a small process-wide pool (at most 64 MiB in all) and the next reserve() of a trace
// that fits takes it: a fresh block costs one page fault per 4 KiB on its first write, which
// was a third of the time of a 10 s batch run (BENCHMARKS.md), and grading and a busy server
// create traces one after another. A fresh block has its first 32 MiB mapped in one call when
// it is taken (MADV_POPULATE_WRITE), so a real-time loop that fills it takes no page faults.
class Trace {
 public:
  Trace() = default;
  Trace(std::vector<std::string> state_columns, std::vector<std::string> estimate_columns);
  Trace(const Trace& other);
  Trace& operator=(const Trace& other);
  Trace(Trace&& other) noexcept;
  Trace& operator=(Trace&& other) noexcept;
  ~Trace();

  std::span<const std::string> column_names() const { return names_; }
  size_t rows() const { return rows_; }
  size_t columns() const { return names_.size(); }
  std::span<const double> column(size_t index) const;
  // Throws std::out_of_range naming the column when absent.
  std::span<const double> column(std::string_view name) const;
  bool has_column(std::string_view name) const;
  void reserve(size_t rows);
  // Frees the rows (the block goes back to the pool); the names stay. rows() is 0 after.
  void release_storage() noexcept;
  // Appends one row of columns() values. Allocates nothing while rows() < the reserved size.
  void append(std::span<const double> row);
  // The columns compute_metrics reads.
  TraceColumns metric_columns() const;
  // CSV with a header line of the column names; numbers with 17 significant digits.
  void write_csv(std::ostream& out) const;

 private:
  const double* column_data(size_t k) const { return data_.get() + k * capacity_; }
  void grow(size_t capacity);
  void release() noexcept;

  std::vector<std::string> names_;
  std::unique_ptr<double[]> data_;   // columns() * capacity_ values
  size_t capacity_ = 0;              // rows per column the block holds
  size_t block_size_ = 0;            // values the block holds (>= columns() * capacity_)
  size_t rows_ = 0;
  std::vector<std::uint8_t> saturated_;
};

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
