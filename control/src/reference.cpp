// Reference signals r(t): constant, steps, sine, square, trapezoid, ramp, chirp and PRBS.
// Every make_* validates its parameters (ParameterError naming the field, the value and what is
// accepted); value() is pure and allocation-free, everything it needs is precomputed here.
#include "maglev/control/reference.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <numbers>
#include <utility>

namespace maglev::control {
namespace {

constexpr double kNotANumber = std::numeric_limits<double>::quiet_NaN();
constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr double kTwoPi = 2.0 * std::numbers::pi;

// ---- validation -------------------------------------------------------------------------------

// Shortest representation that reads back to the same double ("-1", "0.25", "nan", "inf").
std::string format_number(double v) {
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, res.ptr);
}

[[noreturn]] void fail(const std::string& field, const std::string& value,
                       const std::string& accepted) {
  throw ParameterError(field + " = " + value + ": " + accepted);
}
[[noreturn]] void fail(const std::string& field, double value, const std::string& accepted) {
  fail(field, format_number(value), accepted);
}

void require_finite(const std::string& field, double v) {
  if (!std::isfinite(v)) fail(field, v, "must be a finite number");
}
void require_positive(const std::string& field, double v) {
  if (!std::isfinite(v) || !(v > 0.0)) fail(field, v, "must be a finite number > 0");
}
void require_non_negative(const std::string& field, double v) {
  if (!std::isfinite(v) || !(v >= 0.0)) fail(field, v, "must be a finite number >= 0");
}

// ---- periodic helpers -------------------------------------------------------------------------

// Splits u = t/period (u ≥ 0, finite) into whole periods and the phase in [0, 1). A u a few ulps
// below a whole number is taken as that whole number, so that t = k·period computed by the
// caller (rounded either way) always lands at the start of period k.
struct Phase {
  double cycles;
  double frac;
  double tol;  // rounding tolerance on frac, for boundaries inside the period
};
Phase split_phase(double u) {
  const double tol = 8.0 * kEps * std::max(1.0, u);
  double cycles = std::floor(u);
  double frac = u - cycles;
  if (frac >= 1.0 - tol) {
    cycles += 1.0;
    frac = 0.0;
  }
  return {cycles, frac, tol};
}

// Fractional part of a non-negative number of cycles (for sin(2π·c) with a reduced argument).
double frac_part(double c) { return c - std::floor(c); }

// ---- the signals ------------------------------------------------------------------------------

class ConstantReference final : public Reference {
 public:
  explicit ConstantReference(const ConstantParams& p) : p_(p) {}
  double value(double t_s) const override { return std::isnan(t_s) ? kNotANumber : p_.value; }
  std::string type() const override { return "constant"; }
  bool piecewise_constant() const override { return true; }
  std::unique_ptr<Reference> clone() const override {
    return std::make_unique<ConstantReference>(*this);
  }

 private:
  ConstantParams p_;
};

class StepsReference final : public Reference {
 public:
  explicit StepsReference(StepsParams p) : p_(std::move(p)) {}
  double value(double t_s) const override {
    if (std::isnan(t_s)) return kNotANumber;
    const double t = std::max(t_s, 0.0);
    // First step with time_s > t; the one before it (if any) is the last with time_s ≤ t.
    const auto it = std::upper_bound(p_.steps.begin(), p_.steps.end(), t,
                                     [](double x, const Step& s) { return x < s.time_s; });
    return it == p_.steps.begin() ? p_.initial : std::prev(it)->value;
  }
  std::string type() const override { return "steps"; }
  bool piecewise_constant() const override { return true; }
  std::unique_ptr<Reference> clone() const override {
    return std::make_unique<StepsReference>(*this);
  }

 private:
  StepsParams p_;
};

class SineReference final : public Reference {
 public:
  explicit SineReference(const SineParams& p) : p_(p) {}
  double value(double t_s) const override {
    if (std::isnan(t_s)) return kNotANumber;
    const double u = std::max(t_s, 0.0) / p_.period_s;
    if (!std::isfinite(u)) return kNotANumber;
    return p_.offset + p_.amplitude * std::sin(kTwoPi * frac_part(u) + p_.phase_rad);
  }
  std::string type() const override { return "sine"; }
  bool piecewise_constant() const override { return false; }
  std::unique_ptr<Reference> clone() const override {
    return std::make_unique<SineReference>(*this);
  }

 private:
  SineParams p_;
};

class SquareReference final : public Reference {
 public:
  explicit SquareReference(const SquareParams& p) : p_(p) {}
  double value(double t_s) const override {
    if (std::isnan(t_s)) return kNotANumber;
    const double u = std::max(t_s, 0.0) / p_.period_s;
    if (!std::isfinite(u)) return kNotANumber;
    const Phase ph = split_phase(u);
    const bool high = ph.frac < p_.duty - ph.tol;
    return high ? p_.offset + p_.amplitude : p_.offset - p_.amplitude;
  }
  std::string type() const override { return "square"; }
  bool piecewise_constant() const override { return true; }
  std::unique_ptr<Reference> clone() const override {
    return std::make_unique<SquareReference>(*this);
  }

 private:
  SquareParams p_;
};

class TrapezoidReference final : public Reference {
 public:
  explicit TrapezoidReference(const TrapezoidParams& p)
      : p_(p), hold_end_(p.rise_s + p.hold_s), fall_end_(p.rise_s + p.hold_s + p.fall_s) {}
  double value(double t_s) const override {
    if (std::isnan(t_s)) return kNotANumber;
    const double t = std::max(t_s, 0.0);
    if (t < p_.start_s) return p_.offset;
    double tau = t - p_.start_s;
    if (p_.period_s > 0.0) {
      if (!std::isfinite(tau)) return kNotANumber;
      tau = std::fmod(tau, p_.period_s);
    }
    if (tau < p_.rise_s) return p_.offset + p_.amplitude * (tau / p_.rise_s);
    if (tau < hold_end_) return p_.offset + p_.amplitude;
    if (tau < fall_end_) return p_.offset + p_.amplitude * ((fall_end_ - tau) / p_.fall_s);
    return p_.offset;
  }
  std::string type() const override { return "trapezoid"; }
  bool piecewise_constant() const override { return false; }
  std::unique_ptr<Reference> clone() const override {
    return std::make_unique<TrapezoidReference>(*this);
  }

 private:
  TrapezoidParams p_;
  double hold_end_;  // rise_s + hold_s
  double fall_end_;  // rise_s + hold_s + fall_s
};

class RampReference final : public Reference {
 public:
  explicit RampReference(const RampParams& p) : p_(p) {}
  double value(double t_s) const override {
    if (std::isnan(t_s)) return kNotANumber;
    const double t = std::min(std::max(t_s, 0.0), p_.end_s);
    if (t <= p_.start_s || p_.slope_per_s == 0.0) return p_.offset;
    return p_.offset + p_.slope_per_s * (t - p_.start_s);
  }
  std::string type() const override { return "ramp"; }
  bool piecewise_constant() const override { return false; }
  std::unique_ptr<Reference> clone() const override {
    return std::make_unique<RampReference>(*this);
  }

 private:
  RampParams p_;
};

class ChirpReference final : public Reference {
 public:
  explicit ChirpReference(const ChirpParams& p) : p_(p) {
    const double k = p.f1_Hz / p.f0_Hz;
    log_k_ = std::log(k);
    const bool flat = p.f0_Hz == p.f1_Hz;
    double cycles_at_end = 0.0;
    if (p.logarithmic && !flat) {
      cycles_at_end = p.duration_s * (p.f1_Hz - p.f0_Hz) / log_k_;
    } else {
      cycles_at_end = p.duration_s * 0.5 * (p.f0_Hz + p.f1_Hz);
    }
    frac_at_end_ = frac_part(cycles_at_end);
    log_flat_ = flat;
  }
  double value(double t_s) const override {
    if (std::isnan(t_s)) return kNotANumber;
    const double t = std::max(t_s, 0.0);
    if (!std::isfinite(t)) return kNotANumber;
    double cycles = 0.0;  // φ(t)/2π, reduced modulo 1 where it can be large
    if (t <= p_.duration_s) {
      if (!p_.logarithmic || log_flat_) {
        cycles = p_.f0_Hz * t + (p_.f1_Hz - p_.f0_Hz) * t * t / (2.0 * p_.duration_s);
      } else {
        // ∫ f0·k^(s/D) ds = f0·D/ln k · (k^(t/D) − 1)
        cycles = p_.f0_Hz * p_.duration_s / log_k_ * std::expm1(log_k_ * t / p_.duration_s);
      }
    } else {
      cycles = frac_at_end_ + frac_part(p_.f1_Hz * (t - p_.duration_s));
    }
    return p_.offset + p_.amplitude * std::sin(kTwoPi * frac_part(cycles));
  }
  std::string type() const override { return "chirp"; }
  bool piecewise_constant() const override { return false; }
  std::unique_ptr<Reference> clone() const override {
    return std::make_unique<ChirpReference>(*this);
  }

 private:
  ChirpParams p_;
  double log_k_ = 0.0;        // ln(f1/f0)
  double frac_at_end_ = 0.0;  // φ(duration_s)/2π modulo 1
  bool log_flat_ = false;     // f0 == f1: both laws are the constant frequency f0
};

// Maximal-length Fibonacci LFSR taps (polynomial exponents, highest first), orders 2..20.
// Table of Xilinx XAPP052 / Wikipedia "Linear-feedback shift register"; verified by the tests.
struct Taps {
  int count;
  int tap[4];
};
constexpr Taps kTaps[21] = {
    {0, {0, 0, 0, 0}},        {0, {0, 0, 0, 0}},        {2, {2, 1, 0, 0}},
    {2, {3, 2, 0, 0}},        {2, {4, 3, 0, 0}},        {2, {5, 3, 0, 0}},
    {2, {6, 5, 0, 0}},        {2, {7, 6, 0, 0}},        {4, {8, 6, 5, 4}},
    {2, {9, 5, 0, 0}},        {2, {10, 7, 0, 0}},       {2, {11, 9, 0, 0}},
    {4, {12, 11, 10, 4}},     {4, {13, 12, 11, 8}},     {4, {14, 13, 12, 2}},
    {2, {15, 14, 0, 0}},      {4, {16, 15, 13, 4}},     {2, {17, 14, 0, 0}},
    {2, {18, 11, 0, 0}},      {4, {19, 18, 17, 14}},    {2, {20, 17, 0, 0}},
};

void require_order(int order) {
  if (order < 2 || order > 20) fail("order", std::to_string(order), "must be an integer 2..20");
}

class PrbsReference final : public Reference {
 public:
  explicit PrbsReference(const PrbsParams& p)
      : p_(p),
        bits_(std::make_shared<const std::vector<std::uint8_t>>(
            prbs_bits(p.order, p.seed, (std::size_t{1} << p.order) - 1))),
        period_bits_(static_cast<double>(bits_->size())) {}
  double value(double t_s) const override {
    if (std::isnan(t_s)) return kNotANumber;
    const double u = std::max(t_s, 0.0) / p_.bit_period_s;
    if (!std::isfinite(u)) return kNotANumber;
    const double index = std::fmod(split_phase(u).cycles, period_bits_);  // exact
    const bool one = (*bits_)[static_cast<std::size_t>(index)] != 0;
    return one ? p_.offset + p_.amplitude : p_.offset - p_.amplitude;
  }
  std::string type() const override { return "prbs"; }
  bool piecewise_constant() const override { return true; }
  std::unique_ptr<Reference> clone() const override {
    return std::make_unique<PrbsReference>(*this);
  }

 private:
  PrbsParams p_;
  std::shared_ptr<const std::vector<std::uint8_t>> bits_;  // one full LFSR period, shared by clones
  double period_bits_;                                     // 2^order − 1
};

}  // namespace

std::vector<std::uint8_t> prbs_bits(int order, std::uint64_t seed, std::size_t count) {
  require_order(order);
  const std::uint32_t length = (std::uint32_t{1} << order) - 1U;  // also the state mask
  std::uint32_t state = static_cast<std::uint32_t>(seed % length);
  if (state == 0) state = length;
  const Taps& taps = kTaps[order];
  const auto top = static_cast<unsigned>(order - 1);
  std::vector<std::uint8_t> bits(count);
  for (std::size_t k = 0; k < count; ++k) {
    bits[k] = static_cast<std::uint8_t>(state & 1U);
    // Tap at exponent e reads bit (order − e); the feedback enters at the top.
    std::uint32_t feedback = 0;
    for (int j = 0; j < taps.count; ++j) {
      feedback ^= state >> static_cast<unsigned>(order - taps.tap[j]);
    }
    state = (state >> 1U) | ((feedback & 1U) << top);
  }
  return bits;
}

std::unique_ptr<Reference> make_constant(const ConstantParams& p) {
  require_finite("value", p.value);
  return std::make_unique<ConstantReference>(p);
}

std::unique_ptr<Reference> make_steps(const StepsParams& p) {
  require_finite("initial", p.initial);
  for (std::size_t i = 0; i < p.steps.size(); ++i) {
    const std::string name = "steps[" + std::to_string(i) + "]";
    const double t = p.steps[i].time_s;
    require_non_negative(name + ".time_s", t);
    if (i > 0 && !(t > p.steps[i - 1].time_s)) {
      fail(name + ".time_s", t,
           "must be > steps[" + std::to_string(i - 1) +
               "].time_s = " + format_number(p.steps[i - 1].time_s) +
               " (step times strictly increasing)");
    }
    require_finite(name + ".value", p.steps[i].value);
  }
  return std::make_unique<StepsReference>(p);
}

std::unique_ptr<Reference> make_sine(const SineParams& p) {
  require_finite("offset", p.offset);
  require_finite("amplitude", p.amplitude);
  require_positive("period_s", p.period_s);
  require_finite("phase_rad", p.phase_rad);
  return std::make_unique<SineReference>(p);
}

std::unique_ptr<Reference> make_square(const SquareParams& p) {
  require_finite("offset", p.offset);
  require_finite("amplitude", p.amplitude);
  require_positive("period_s", p.period_s);
  if (!(p.duty > 0.0 && p.duty < 1.0)) fail("duty", p.duty, "must be a number with 0 < duty < 1");
  return std::make_unique<SquareReference>(p);
}

std::unique_ptr<Reference> make_trapezoid(const TrapezoidParams& p) {
  require_finite("offset", p.offset);
  require_finite("amplitude", p.amplitude);
  require_non_negative("start_s", p.start_s);
  require_positive("rise_s", p.rise_s);
  require_non_negative("hold_s", p.hold_s);
  require_positive("fall_s", p.fall_s);
  const double pattern = p.rise_s + p.hold_s + p.fall_s;
  if (p.period_s != 0.0 && !(std::isfinite(p.period_s) && p.period_s >= pattern)) {
    fail("period_s", p.period_s,
         "must be 0 (not periodic) or a finite number >= rise_s + hold_s + fall_s = " +
             format_number(pattern));
  }
  return std::make_unique<TrapezoidReference>(p);
}

std::unique_ptr<Reference> make_ramp(const RampParams& p) {
  require_finite("offset", p.offset);
  require_finite("slope_per_s", p.slope_per_s);
  require_non_negative("start_s", p.start_s);
  if (std::isnan(p.end_s) || !(p.end_s > p.start_s)) {
    fail("end_s", p.end_s,
         "must be a number > start_s = " + format_number(p.start_s) + " (may be +infinity)");
  }
  return std::make_unique<RampReference>(p);
}

std::unique_ptr<Reference> make_chirp(const ChirpParams& p) {
  require_finite("offset", p.offset);
  require_finite("amplitude", p.amplitude);
  require_positive("f0_Hz", p.f0_Hz);
  require_positive("f1_Hz", p.f1_Hz);
  require_positive("duration_s", p.duration_s);
  return std::make_unique<ChirpReference>(p);
}

std::unique_ptr<Reference> make_prbs(const PrbsParams& p) {
  require_finite("offset", p.offset);
  require_finite("amplitude", p.amplitude);
  require_positive("bit_period_s", p.bit_period_s);
  require_order(p.order);
  return std::make_unique<PrbsReference>(p);
}

}  // namespace maglev::control
