// The Trace and its pool of blocks (see trace.h).
#include "maglev/control/trace.h"

#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <mutex>
#include <ostream>
#include <stdexcept>
#include <utility>

namespace maglev::control {

namespace {

// Blocks of destroyed traces, kept for the next trace that fits (see loop.h). Blocks above
// kMaxBlockValues are freed at once; the pool frees its oldest block when full.
class BlockPool {
 public:
  static BlockPool& instance() {
    static BlockPool pool;
    return pool;
  }
  // A block of at least `values` values (uninitialized), and its size.
  std::pair<std::unique_ptr<double[]>, size_t> take(size_t values) {
    {
      std::lock_guard lock(mutex_);
      size_t best = blocks_.size();
      for (size_t k = 0; k < blocks_.size(); ++k)
        if (blocks_[k].second >= values && (best == blocks_.size() || blocks_[k].second < blocks_[best].second))
          best = k;
      if (best < blocks_.size()) {
        auto block = std::move(blocks_[best]);
        blocks_.erase(blocks_.begin() + static_cast<std::ptrdiff_t>(best));
        held_ -= block.second;
        return block;
      }
    }
    std::unique_ptr<double[]> block(new double[values]);
    populate(block.get(), values);
    return {std::move(block), values};
  }
  // Maps the first kPopulateValues values of a fresh block in one call, where the kernel can
  // (Linux >= 5.14): the trace is then written without page faults, which on this project's
  // virtual machines cost 11-14 us per 4 KiB page against 7.5 us populated in one call, and
  // which a real-time session would otherwise take in its loop (BENCHMARKS.md). Best effort:
  // an older kernel or a refusal leaves the pages to fault in as they are written.
  static void populate(double* block, size_t values) noexcept {
#ifdef MADV_POPULATE_WRITE
    static const auto page = static_cast<std::uintptr_t>(sysconf(_SC_PAGESIZE));
    const auto begin = reinterpret_cast<std::uintptr_t>(block);
    const auto end = begin + std::min(values, kPopulateValues) * sizeof(double);
    const std::uintptr_t first = (begin + page - 1) / page * page, last = end / page * page;
    if (last > first) madvise(reinterpret_cast<void*>(first), last - first, MADV_POPULATE_WRITE);
#else
    (void)block;
    (void)values;
#endif
  }
  void give(std::unique_ptr<double[]> block, size_t values) noexcept {
    if (!block || values > kMaxBlockValues) return;
    try {
      std::lock_guard lock(mutex_);
      while (!blocks_.empty() && held_ + values > kMaxHeldValues) {
        held_ -= blocks_.front().second;
        blocks_.erase(blocks_.begin());
      }
      blocks_.emplace_back(std::move(block), values);
      held_ += values;
    } catch (...) {
      // Out of memory for the pool's list: the block is freed instead.
    }
  }

 private:
  static constexpr size_t kMaxHeldValues = (64u << 20) / sizeof(double);
  static constexpr size_t kMaxBlockValues = (16u << 20) / sizeof(double);
  static constexpr size_t kPopulateValues = (32u << 20) / sizeof(double);
  std::mutex mutex_;
  std::vector<std::pair<std::unique_ptr<double[]>, size_t>> blocks_;
  size_t held_ = 0;
};

}  // namespace

Trace::Trace(std::vector<std::string> state_columns, std::vector<std::string> estimate_columns) {
  names_ = {"t_s", "reference_m", "gap_m", "measured_gap_m", "command", "saturated"};
  for (auto& s : state_columns) names_.push_back(std::move(s));
  for (auto& s : estimate_columns) names_.push_back(std::move(s));
}

Trace::Trace(const Trace& other) : names_(other.names_), saturated_(other.saturated_) {
  if (other.rows_ > 0) {
    grow(other.rows_);
    for (size_t k = 0; k < names_.size(); ++k)
      std::copy_n(other.column_data(k), other.rows_, data_.get() + k * capacity_);
  }
  rows_ = other.rows_;
}

Trace& Trace::operator=(const Trace& other) {
  if (this != &other) {
    Trace copy(other);
    *this = std::move(copy);
  }
  return *this;
}

Trace::Trace(Trace&& other) noexcept
    : names_(std::move(other.names_)),
      data_(std::move(other.data_)),
      capacity_(std::exchange(other.capacity_, 0)),
      block_size_(std::exchange(other.block_size_, 0)),
      rows_(std::exchange(other.rows_, 0)),
      saturated_(std::move(other.saturated_)) {}

Trace& Trace::operator=(Trace&& other) noexcept {
  if (this != &other) {
    release();
    names_ = std::move(other.names_);
    data_ = std::move(other.data_);
    capacity_ = std::exchange(other.capacity_, 0);
    block_size_ = std::exchange(other.block_size_, 0);
    rows_ = std::exchange(other.rows_, 0);
    saturated_ = std::move(other.saturated_);
  }
  return *this;
}

Trace::~Trace() { release(); }

void Trace::release() noexcept {
  BlockPool::instance().give(std::move(data_), block_size_);
  data_.reset();
  capacity_ = block_size_ = 0;
}

void Trace::release_storage() noexcept {
  release();
  rows_ = 0;
  std::vector<std::uint8_t>().swap(saturated_);
}

void Trace::grow(size_t capacity) {
  const size_t n = names_.size();
  if (n == 0 || capacity <= capacity_) return;
  auto [block, size] = BlockPool::instance().take(n * capacity);
  for (size_t k = 0; k < n && rows_ > 0; ++k) std::copy_n(column_data(k), rows_, block.get() + k * capacity);
  BlockPool::instance().give(std::move(data_), block_size_);
  data_ = std::move(block);
  block_size_ = size;
  capacity_ = capacity;
}

std::span<const double> Trace::column(size_t index) const {
  if (index >= names_.size()) throw std::out_of_range("trace column index out of range");
  if (!data_) return {};
  return {column_data(index), rows_};
}

bool Trace::has_column(std::string_view name) const {
  for (const auto& n : names_)
    if (n == name) return true;
  return false;
}

std::span<const double> Trace::column(std::string_view name) const {
  for (size_t k = 0; k < names_.size(); ++k)
    if (names_[k] == name) return column(k);
  throw std::out_of_range("trace has no column '" + std::string(name) + "'");
}

void Trace::reserve(size_t rows) {
  grow(rows);
  saturated_.reserve(rows);
}

void Trace::append(std::span<const double> row) {
  if (row.size() != names_.size()) throw std::invalid_argument("trace row has the wrong size");
  if (rows_ == capacity_) grow(std::max<size_t>(1024, 2 * capacity_));
  double* base = data_.get() + rows_;
  for (size_t k = 0; k < row.size(); ++k) base[k * capacity_] = row[k];
  saturated_.push_back(row[5] != 0.0 ? 1 : 0);
  ++rows_;
}

TraceColumns Trace::metric_columns() const {
  TraceColumns c;
  c.t_s = column(0);
  c.reference_m = column(1);
  c.gap_m = column(2);
  c.measured_gap_m = column(3);
  c.command = column(4);
  c.saturated = saturated_;
  if (has_column("coil_current_A")) c.current_A = column("coil_current_A");
  if (has_column("current_estimate_A")) c.current_estimate_A = column("current_estimate_A");
  return c;
}

void Trace::write_csv(std::ostream& out) const {
  std::string line;
  for (size_t k = 0; k < names_.size(); ++k) line += (k ? "," : "") + names_[k];
  out << line << '\n';
  for (size_t r = 0; r < rows(); ++r) {
    line.clear();
    for (size_t k = 0; k < names_.size(); ++k) {
      if (k) line += ',';
      const double v = column_data(k)[r];
      append_csv_number(line, k == 5 && v != 0.0 ? 1.0 : v);   // saturated: 0 or 1
    }
    out << line << '\n';
  }
}

void append_csv_number(std::string& out, double value) {
  char buf[32];
  const int n = std::snprintf(buf, sizeof buf, "%.17g", value);
  out.append(buf, static_cast<std::size_t>(n));
}

}  // namespace maglev::control
