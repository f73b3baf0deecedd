// What a run records: the Trace, one row per sample, and the CSV form of its numbers that
// every writer of a trace uses (the CLI's --csv, the server's trace.csv export).
#pragma once

#include "maglev/control/metrics.h"

#include <cstddef>
#include <cstdint>
#include <iosfwd>
#include <memory>
#include <span>
#include <string>
#include <string_view>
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
  // CSV with a header line of the column names; numbers as append_csv_number writes them.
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

// A number of a trace in CSV: 17 significant digits (printf's %.17g), enough to read back the
// same double.
void append_csv_number(std::string& out, double value);

}  // namespace maglev::control
