// Tests of the reference signals (reference.h): exact values at chosen times, boundaries,
// periodicity, chirp instantaneous frequency, the PRBS LFSR period, validation messages, and that
// value() does not allocate.
#include "alloc_counter.h"

#include "maglev/control/reference.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <new>
#include <numbers>
#include <string>
#include <vector>

namespace maglev::control {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kPi = std::numbers::pi;

// Expects `make()` to throw ParameterError whose message contains every one of `parts`.
template <typename F>
void expect_parameter_error(F make, const std::vector<std::string>& parts) {
  try {
    make();
    ADD_FAILURE() << "no ParameterError; expected one mentioning " << parts.front();
  } catch (const ParameterError& e) {
    const std::string msg = e.what();
    for (const auto& part : parts) {
      EXPECT_NE(msg.find(part), std::string::npos) << "message \"" << msg << "\" lacks \"" << part
                                                   << "\"";
    }
  }
}

// ---- constant ---------------------------------------------------------------------------------

TEST(ReferenceConstant, ValueEverywhere) {
  const auto r = make_constant({0.009});
  EXPECT_EQ(r->type(), "constant");
  EXPECT_TRUE(r->piecewise_constant());
  EXPECT_EQ(r->value(0.0), 0.009);
  EXPECT_EQ(r->value(123.456), 0.009);
  EXPECT_EQ(r->value(-1.0), 0.009);
  EXPECT_TRUE(std::isnan(r->value(kNan)));
}

TEST(ReferenceConstant, Validation) {
  expect_parameter_error([] { make_constant({kNan}); }, {"value = nan", "finite"});
  expect_parameter_error([] { make_constant({kInf}); }, {"value = inf"});
}

// ---- steps ------------------------------------------------------------------------------------

TEST(ReferenceSteps, ValuesAndBoundaries) {
  const auto r = make_steps({1.0, {{1.0, 2.0}, {3.0, 5.0}, {3.5, -1.0}}});
  EXPECT_EQ(r->type(), "steps");
  EXPECT_TRUE(r->piecewise_constant());
  EXPECT_EQ(r->value(-1.0), 1.0);  // t < 0 gives r(0)
  EXPECT_EQ(r->value(0.0), 1.0);
  EXPECT_EQ(r->value(std::nextafter(1.0, 0.0)), 1.0);
  EXPECT_EQ(r->value(1.0), 2.0);  // exactly at a step time: the new value
  EXPECT_EQ(r->value(2.999), 2.0);
  EXPECT_EQ(r->value(3.0), 5.0);
  EXPECT_EQ(r->value(3.4999), 5.0);
  EXPECT_EQ(r->value(3.5), -1.0);
  EXPECT_EQ(r->value(1e9), -1.0);
  EXPECT_EQ(r->value(kInf), -1.0);
  EXPECT_TRUE(std::isnan(r->value(kNan)));
}

TEST(ReferenceSteps, StepAtZeroAndEmpty) {
  const auto at_zero = make_steps({1.0, {{0.0, 4.0}}});
  EXPECT_EQ(at_zero->value(0.0), 4.0);
  EXPECT_EQ(at_zero->value(-0.5), 4.0);  // r(0)
  const auto empty = make_steps({7.0, {}});
  EXPECT_EQ(empty->value(0.0), 7.0);
  EXPECT_EQ(empty->value(100.0), 7.0);
}

TEST(ReferenceSteps, Validation) {
  expect_parameter_error([] { make_steps({kNan, {}}); }, {"initial = nan"});
  expect_parameter_error([] { make_steps({0.0, {{-1.0, 1.0}}}); },
                         {"steps[0].time_s = -1", ">= 0"});
  expect_parameter_error([] { make_steps({0.0, {{1.0, 1.0}, {2.0, 2.0}, {2.0, 3.0}}}); },
                         {"steps[2].time_s = 2", "steps[1].time_s = 2", "increasing"});
  expect_parameter_error([] { make_steps({0.0, {{1.0, 1.0}, {0.5, 2.0}}}); },
                         {"steps[1].time_s = 0.5"});
  expect_parameter_error([] { make_steps({0.0, {{1.0, 1.0}, {kInf, 2.0}}}); },
                         {"steps[1].time_s = inf"});
  expect_parameter_error([] { make_steps({0.0, {{1.0, 1.0}, {2.0, kNan}}}); },
                         {"steps[1].value = nan"});
}

// ---- sine -------------------------------------------------------------------------------------

TEST(ReferenceSine, ValuesAndPeriodicity) {
  const auto r = make_sine({1.0, 2.0, 4.0, 0.0});
  EXPECT_EQ(r->type(), "sine");
  EXPECT_FALSE(r->piecewise_constant());
  EXPECT_NEAR(r->value(0.0), 1.0, 1e-15);
  EXPECT_NEAR(r->value(1.0), 3.0, 1e-15);
  EXPECT_NEAR(r->value(2.0), 1.0, 1e-14);
  EXPECT_NEAR(r->value(3.0), -1.0, 1e-15);
  EXPECT_NEAR(r->value(0.5), 1.0 + std::sqrt(2.0), 1e-14);
  EXPECT_EQ(r->value(-3.0), r->value(0.0));
  for (double t = 0.0; t < 4.0; t += 0.137) {
    EXPECT_NEAR(r->value(t + 4.0), r->value(t), 1e-12);
    EXPECT_NEAR(r->value(t + 4000.0), r->value(t), 1e-9);
  }
  const auto shifted = make_sine({0.0, 1.0, 2.0, kPi / 2.0});
  EXPECT_NEAR(shifted->value(0.0), 1.0, 1e-15);
  EXPECT_NEAR(shifted->value(1.0), -1.0, 1e-15);
  EXPECT_TRUE(std::isnan(r->value(kInf)));
}

TEST(ReferenceSine, Validation) {
  const auto bad_period = [](double p) { return [p] { make_sine({0.0, 1.0, p, 0.0}); }; };
  try {
    make_sine({0.0, 1.0, -1.0, 0.0});
    ADD_FAILURE() << "no error";
  } catch (const ParameterError& e) {
    EXPECT_STREQ(e.what(), "period_s = -1: must be a finite number > 0");
  }
  expect_parameter_error(bad_period(0.0), {"period_s = 0", "> 0"});
  expect_parameter_error(bad_period(kInf), {"period_s = inf"});
  expect_parameter_error(bad_period(kNan), {"period_s = nan"});
  expect_parameter_error([] { make_sine({kNan, 1.0, 1.0, 0.0}); }, {"offset = nan"});
  expect_parameter_error([] { make_sine({0.0, kInf, 1.0, 0.0}); }, {"amplitude = inf"});
  expect_parameter_error([] { make_sine({0.0, 1.0, 1.0, kNan}); }, {"phase_rad = nan"});
}

// ---- square -----------------------------------------------------------------------------------

TEST(ReferenceSquare, ValuesAndBoundaries) {
  const auto r = make_square({0.01, 0.002, 2.0, 0.25});
  EXPECT_EQ(r->type(), "square");
  EXPECT_TRUE(r->piecewise_constant());
  const double high = 0.01 + 0.002, low = 0.01 - 0.002;
  EXPECT_EQ(r->value(0.0), high);
  EXPECT_EQ(r->value(0.49), high);
  EXPECT_EQ(r->value(0.5), low);  // duty boundary: the new value
  EXPECT_EQ(r->value(1.99), low);
  EXPECT_EQ(r->value(2.0), high);  // period boundary
  EXPECT_EQ(r->value(2.5), low);
  EXPECT_EQ(r->value(-1.0), high);
  EXPECT_TRUE(std::isnan(r->value(kInf)));
}

TEST(ReferenceSquare, LoopTimesLandOnTheRightSideOfEveryEdge) {
  // t = k·Ts as a loop computes it; edges every 0.05 s (period 0.1 s, duty 0.5) are not
  // representable, and k·Ts rounds to either side of them.
  const auto r = make_square({0.0, 1.0, 0.1, 0.5});
  const double ts = 0.001;
  for (long k = 0; k < 20000; ++k) {
    const bool expect_high = (k % 100) < 50;
    const double t = static_cast<double>(k) * ts;
    ASSERT_EQ(r->value(t), expect_high ? 1.0 : -1.0) << "k = " << k << ", t = " << t;
  }
}

TEST(ReferenceSquare, Validation) {
  expect_parameter_error([] { make_square({0.0, 1.0, 1.0, 0.0}); }, {"duty = 0", "0 < duty < 1"});
  expect_parameter_error([] { make_square({0.0, 1.0, 1.0, 1.0}); }, {"duty = 1"});
  expect_parameter_error([] { make_square({0.0, 1.0, 1.0, kNan}); }, {"duty = nan"});
  expect_parameter_error([] { make_square({0.0, 1.0, -2.0, 0.5}); }, {"period_s = -2"});
  expect_parameter_error([] { make_square({0.0, kNan, 1.0, 0.5}); }, {"amplitude = nan"});
  expect_parameter_error([] { make_square({kInf, 1.0, 1.0, 0.5}); }, {"offset = inf"});
}

// ---- trapezoid --------------------------------------------------------------------------------

TEST(ReferenceTrapezoid, SinglePattern) {
  // offset 1, amplitude 2, start 1, rise 2, hold 1, fall 1, not periodic.
  const auto r = make_trapezoid({1.0, 2.0, 1.0, 2.0, 1.0, 1.0, 0.0});
  EXPECT_EQ(r->type(), "trapezoid");
  EXPECT_FALSE(r->piecewise_constant());
  EXPECT_DOUBLE_EQ(r->value(0.0), 1.0);
  EXPECT_DOUBLE_EQ(r->value(1.0), 1.0);
  EXPECT_DOUBLE_EQ(r->value(2.0), 2.0);
  EXPECT_DOUBLE_EQ(r->value(3.0), 3.0);
  EXPECT_DOUBLE_EQ(r->value(3.5), 3.0);
  EXPECT_DOUBLE_EQ(r->value(4.0), 3.0);
  EXPECT_DOUBLE_EQ(r->value(4.5), 2.0);
  EXPECT_DOUBLE_EQ(r->value(5.0), 1.0);
  EXPECT_DOUBLE_EQ(r->value(100.0), 1.0);
  EXPECT_DOUBLE_EQ(r->value(kInf), 1.0);
}

TEST(ReferenceTrapezoid, Periodic) {
  const auto r = make_trapezoid({1.0, 2.0, 1.0, 2.0, 1.0, 1.0, 6.0});
  EXPECT_DOUBLE_EQ(r->value(0.5), 1.0);  // before start_s
  EXPECT_DOUBLE_EQ(r->value(6.0), 1.0);  // idle part of the first period
  EXPECT_DOUBLE_EQ(r->value(7.0), 1.0);  // second period starts
  EXPECT_DOUBLE_EQ(r->value(8.0), 2.0);
  EXPECT_DOUBLE_EQ(r->value(9.5), 3.0);
  EXPECT_DOUBLE_EQ(r->value(10.5), 2.0);
  for (double t = 1.0; t < 7.0; t += 0.173) {
    EXPECT_NEAR(r->value(t + 6.0), r->value(t), 1e-12);
    EXPECT_NEAR(r->value(t + 600.0), r->value(t), 1e-9);
  }
  // Period equal to the pattern (no idle part), zero hold: a triangle wave.
  const auto tri = make_trapezoid({0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 2.0});
  EXPECT_DOUBLE_EQ(tri->value(0.5), 0.5);
  EXPECT_DOUBLE_EQ(tri->value(1.0), 1.0);
  EXPECT_DOUBLE_EQ(tri->value(1.5), 0.5);
  EXPECT_DOUBLE_EQ(tri->value(2.5), 0.5);
  EXPECT_DOUBLE_EQ(tri->value(3.0), 1.0);
}

TEST(ReferenceTrapezoid, Validation) {
  // Fields in order: offset, amplitude, start_s, rise_s, hold_s, fall_s, period_s.
  expect_parameter_error([] { make_trapezoid({0, 1, 0, 0.0, 1, 1, 0}); }, {"rise_s = 0", "> 0"});
  expect_parameter_error([] { make_trapezoid({0, 1, 0, 1, 1, -1.0, 0}); }, {"fall_s = -1"});
  expect_parameter_error([] { make_trapezoid({0, 1, 0, 1, -0.5, 1, 0}); }, {"hold_s = -0.5"});
  expect_parameter_error([] { make_trapezoid({0, 1, -1.0, 1, 1, 1, 0}); }, {"start_s = -1"});
  expect_parameter_error([] { make_trapezoid({0, 1, 0, 1, 1, 1, 2.5}); },
                         {"period_s = 2.5", "rise_s + hold_s + fall_s = 3"});
  expect_parameter_error([] { make_trapezoid({0, 1, 0, 1, 1, 1, -3.0}); }, {"period_s = -3"});
  expect_parameter_error([] { make_trapezoid({0, 1, 0, 1, 1, 1, kInf}); }, {"period_s = inf"});
  expect_parameter_error([] { make_trapezoid({0, kNan, 0, 1, 1, 1, 0}); }, {"amplitude = nan"});
  expect_parameter_error([] { make_trapezoid({kNan, 1, 0, 1, 1, 1, 0}); }, {"offset = nan"});
}

// ---- ramp -------------------------------------------------------------------------------------

TEST(ReferenceRamp, Values) {
  const auto r = make_ramp({2.0, 0.5, 1.0, 3.0});
  EXPECT_EQ(r->type(), "ramp");
  EXPECT_FALSE(r->piecewise_constant());
  EXPECT_DOUBLE_EQ(r->value(0.0), 2.0);
  EXPECT_DOUBLE_EQ(r->value(1.0), 2.0);
  EXPECT_DOUBLE_EQ(r->value(2.0), 2.5);
  EXPECT_DOUBLE_EQ(r->value(3.0), 3.0);
  EXPECT_DOUBLE_EQ(r->value(10.0), 3.0);  // held after end_s
  EXPECT_DOUBLE_EQ(r->value(kInf), 3.0);
  const auto open = make_ramp({2.0, -0.5, 1.0, kInf});
  EXPECT_DOUBLE_EQ(open->value(100.0), 2.0 - 0.5 * 99.0);
  const auto flat = make_ramp({2.0, 0.0, 0.0, kInf});
  EXPECT_DOUBLE_EQ(flat->value(kInf), 2.0);
}

TEST(ReferenceRamp, Validation) {
  expect_parameter_error([] { make_ramp({0.0, 1.0, 1.0, 1.0}); }, {"end_s = 1", "start_s = 1"});
  expect_parameter_error([] { make_ramp({0.0, 1.0, 1.0, kNan}); }, {"end_s = nan"});
  expect_parameter_error([] { make_ramp({0.0, 1.0, -1.0, 2.0}); }, {"start_s = -1"});
  expect_parameter_error([] { make_ramp({0.0, kInf, 0.0, 2.0}); }, {"slope_per_s = inf"});
  expect_parameter_error([] { make_ramp({kNan, 1.0, 0.0, 2.0}); }, {"offset = nan"});
}

// ---- chirp ------------------------------------------------------------------------------------

TEST(ReferenceChirp, LinearValues) {
  // f(t) = 1 + t Hz over 2 s, so φ(t)/2π = t + t²/2.
  const auto r = make_chirp({0.5, 2.0, 1.0, 3.0, 2.0, false});
  EXPECT_EQ(r->type(), "chirp");
  EXPECT_FALSE(r->piecewise_constant());
  EXPECT_NEAR(r->value(0.0), 0.5, 1e-15);
  EXPECT_NEAR(r->value(0.5), 0.5 - std::sqrt(2.0), 1e-12);  // 0.625 cycles
  EXPECT_NEAR(r->value(1.0), 0.5, 1e-12);                   // 1.5 cycles
  EXPECT_NEAR(r->value(2.0), 0.5, 1e-12);                   // 4 cycles
  EXPECT_NEAR(r->value(2.0 + 1.0 / 12.0), 2.5, 1e-12);      // then at 3 Hz: +0.25 cycle
  EXPECT_NEAR(r->value(2.0 + 0.5), 0.5 + 2.0 * std::sin(2.0 * kPi * 1.5), 1e-12);
}

TEST(ReferenceChirp, LogarithmicValues) {
  // f(t) = 2^t Hz over 2 s (f0 = 1, f1 = 4): φ(t)/2π = (2^t − 1)/ln 2.
  const auto r = make_chirp({0.0, 1.0, 1.0, 4.0, 2.0, true});
  EXPECT_NEAR(r->value(0.0), 0.0, 1e-15);
  for (double t : {0.3, 1.0, 1.7, 2.0}) {
    EXPECT_NEAR(r->value(t), std::sin(2.0 * kPi * (std::exp2(t) - 1.0) / std::log(2.0)), 1e-12);
  }
  const double cycles_at_end = 3.0 / std::log(2.0);
  EXPECT_NEAR(r->value(2.3), std::sin(2.0 * kPi * (cycles_at_end + 4.0 * 0.3)), 1e-12);
  // f0 == f1: a sine at f0 in both laws.
  const auto flat = make_chirp({0.0, 1.0, 2.0, 2.0, 1.0, true});
  EXPECT_NEAR(flat->value(0.125), 1.0, 1e-14);
  EXPECT_NEAR(flat->value(1.125), 1.0, 1e-12);
}

// Zero crossings of r − offset, each located by bisection to ~1e-13 s.
std::vector<double> zero_crossings(const Reference& r, double offset, double t_end, double dt) {
  std::vector<double> out;
  double t_prev = dt;  // skip the crossing at t = 0
  double v_prev = r.value(t_prev) - offset;
  for (double t = 2 * dt; t <= t_end; t += dt) {
    const double v = r.value(t) - offset;
    if ((v_prev < 0.0) != (v < 0.0)) {
      double a = t_prev, b = t;
      for (int i = 0; i < 60; ++i) {
        const double m = 0.5 * (a + b);
        if (((r.value(m) - offset) < 0.0) == (v_prev < 0.0)) a = m; else b = m;
      }
      out.push_back(0.5 * (a + b));
    }
    t_prev = t;
    v_prev = v;
  }
  return out;
}

TEST(ReferenceChirp, LinearInstantaneousFrequencyFromZeroCrossings) {
  // f(t) = 1 + t for t ≤ 10, then 11 Hz. Between consecutive zero crossings the phase advances
  // by π, so 1/(2·spacing) is the mean frequency over the interval — for a linear law, f at the
  // interval's midpoint.
  const double f0 = 1.0, f1 = 11.0, d = 10.0;
  const auto r = make_chirp({0.3, 1.0, f0, f1, d, false});
  const auto z = zero_crossings(*r, 0.3, 12.0, 1e-3);
  ASSERT_GT(z.size(), 100U);
  int checked_sweep = 0, checked_after = 0;
  for (std::size_t i = 1; i < z.size(); ++i) {
    const double a = z[i - 1], b = z[i];
    const double measured = 0.5 / (b - a);
    if (b <= d) {
      EXPECT_NEAR(measured, f0 + (f1 - f0) * 0.5 * (a + b) / d, 1e-8) << "at t = " << a;
      ++checked_sweep;
    } else if (a >= d) {
      EXPECT_NEAR(measured, f1, 1e-8) << "at t = " << a;
      ++checked_after;
    }
  }
  EXPECT_GT(checked_sweep, 50);
  EXPECT_GT(checked_after, 20);
}

TEST(ReferenceChirp, LogarithmicInstantaneousFrequencyFromZeroCrossings) {
  // f(t) = f0·(f1/f0)^(t/D) = 0.5·2^(t/2) for t ≤ 8 (f1 = 8), then 8 Hz. Between consecutive
  // zero crossings a, b the phase advances by π: ∫_a^b f = (f(b) − f(a))/λ = 1/2, λ = ln 2 / 2.
  const double f0 = 0.5, f1 = 8.0, d = 8.0;
  const double lambda = std::log(f1 / f0) / d;
  const auto f = [&](double t) { return f0 * std::exp(lambda * t); };
  const auto r = make_chirp({0.0, 1.5, f0, f1, d, true});
  const auto z = zero_crossings(*r, 0.0, 10.0, 1e-3);
  int checked_sweep = 0, checked_after = 0;
  for (std::size_t i = 1; i < z.size(); ++i) {
    const double a = z[i - 1], b = z[i];
    if (b <= d) {
      EXPECT_NEAR((f(b) - f(a)) / lambda, 0.5, 1e-8) << "at t = " << a;
      // and 1/(2·spacing) is close to f at the midpoint (second-order error)
      EXPECT_NEAR(0.5 / (b - a), f(0.5 * (a + b)), 0.01 * f(0.5 * (a + b)));
      ++checked_sweep;
    } else if (a >= d) {
      EXPECT_NEAR(0.5 / (b - a), f1, 1e-8);
      ++checked_after;
    }
  }
  EXPECT_GT(checked_sweep, 30);
  EXPECT_GT(checked_after, 20);
}

TEST(ReferenceChirp, Validation) {
  expect_parameter_error([] { make_chirp({0, 1, 0.0, 1, 1, false}); }, {"f0_Hz = 0", "> 0"});
  expect_parameter_error([] { make_chirp({0, 1, 1, -2.0, 1, true}); }, {"f1_Hz = -2"});
  expect_parameter_error([] { make_chirp({0, 1, 1, 2, 0.0, false}); }, {"duration_s = 0"});
  expect_parameter_error([] { make_chirp({0, 1, 1, 2, kInf, false}); }, {"duration_s = inf"});
  expect_parameter_error([] { make_chirp({0, kNan, 1, 2, 1, false}); }, {"amplitude = nan"});
  expect_parameter_error([] { make_chirp({kNan, 1, 1, 2, 1, false}); }, {"offset = nan"});
}

// ---- prbs -------------------------------------------------------------------------------------

TEST(ReferencePrbs, Order3KnownSequence) {
  // Taps x³ + x² + 1 from state 001: worked by hand, 1 0 0 1 0 1 1, then it repeats.
  const std::vector<std::uint8_t> expected = {1, 0, 0, 1, 0, 1, 1, 1, 0, 0, 1, 0, 1, 1};
  EXPECT_EQ(prbs_bits(3, 1, 14), expected);
  // Seed 2 starts from state 010, reached from 001 after two bits: the same sequence shifted.
  const auto from2 = prbs_bits(3, 2, 7);
  const std::vector<std::uint8_t> shifted = {0, 1, 0, 1, 1, 1, 0};
  EXPECT_EQ(from2, shifted);
  // Seed 0 (and seed 7 = 2^3 − 1) map to state 111.
  EXPECT_EQ(prbs_bits(3, 0, 7), prbs_bits(3, 7, 7));
  EXPECT_EQ(prbs_bits(3, 1, 7), prbs_bits(3, 8, 7));
}

TEST(ReferencePrbs, MaximalLengthForEveryOrder) {
  for (int order = 2; order <= 20; ++order) {
    SCOPED_TRACE("order " + std::to_string(order));
    const std::size_t length = (std::size_t{1} << order) - 1;
    const auto bits = prbs_bits(order, 12345, 2 * length);
    // Period divides 2^order − 1 ...
    bool repeats = true;
    for (std::size_t k = 0; k < length && repeats; ++k) repeats = bits[k] == bits[k + length];
    EXPECT_TRUE(repeats);
    // ... and no proper divisor is a period, so it is exactly 2^order − 1.
    for (std::size_t d = 1; d < length; ++d) {
      if (length % d != 0) continue;
      bool d_periodic = true;
      for (std::size_t k = 0; k < length && d_periodic; ++k) d_periodic = bits[k] == bits[k + d];
      EXPECT_FALSE(d_periodic) << "period " << d;
    }
    std::size_t ones = 0;
    for (std::size_t k = 0; k < length; ++k) ones += bits[k];
    EXPECT_EQ(ones, std::size_t{1} << (order - 1));
  }
}

TEST(ReferencePrbs, ValueFollowsTheBitsPerBitPeriod) {
  const PrbsParams p{0.01, 0.001, 0.02, 7, 99};
  const auto r = make_prbs(p);
  EXPECT_EQ(r->type(), "prbs");
  EXPECT_TRUE(r->piecewise_constant());
  const std::size_t length = 127;
  const auto bits = prbs_bits(7, 99, 3 * length);
  const double one = 0.01 + 0.001, zero = 0.01 - 0.001;
  for (std::size_t k = 0; k < 3 * length; ++k) {
    const double expect = bits[k] ? one : zero;
    const double start = static_cast<double>(k) * 0.02;  // as a loop computes it
    ASSERT_EQ(r->value(start), expect) << "bit " << k << " at its start";
    ASSERT_EQ(r->value(start + 0.01), expect) << "bit " << k << " mid-bit";
    ASSERT_EQ(r->value(start + 0.0199), expect) << "bit " << k << " end";
  }
  // Periodic with 127 bits; 1 ms sample times land on the right bit.
  for (long i = 0; i < 20000; ++i) {
    const double t = static_cast<double>(i) * 0.001;
    const std::size_t bit = static_cast<std::size_t>(i / 20) % length;
    ASSERT_EQ(r->value(t), bits[bit] ? one : zero) << "t = " << t;
  }
  EXPECT_EQ(r->value(-1.0), r->value(0.0));
  EXPECT_TRUE(std::isfinite(r->value(1e300)));
  EXPECT_TRUE(std::isnan(r->value(kInf)));
  // Same seed, same sequence; another seed, another start.
  const auto again = make_prbs(p);
  const auto other = make_prbs({0.01, 0.001, 0.02, 7, 100});
  bool differs = false;
  for (int k = 0; k < 127; ++k) {
    const double t = 0.02 * k + 0.01;
    EXPECT_EQ(again->value(t), r->value(t));
    differs = differs || other->value(t) != r->value(t);
  }
  EXPECT_TRUE(differs);
}

TEST(ReferencePrbs, Validation) {
  expect_parameter_error([] { make_prbs({0, 1, 0.01, 1, 1}); }, {"order = 1", "2..20"});
  expect_parameter_error([] { make_prbs({0, 1, 0.01, 21, 1}); }, {"order = 21"});
  expect_parameter_error([] { make_prbs({0, 1, 0.0, 9, 1}); }, {"bit_period_s = 0", "> 0"});
  expect_parameter_error([] { make_prbs({0, 1, kNan, 9, 1}); }, {"bit_period_s = nan"});
  expect_parameter_error([] { make_prbs({0, kInf, 0.01, 9, 1}); }, {"amplitude = inf"});
  expect_parameter_error([] { make_prbs({kNan, 1, 0.01, 9, 1}); }, {"offset = nan"});
  expect_parameter_error([] { prbs_bits(0, 1, 10); }, {"order = 0"});
}

// ---- common behaviour -------------------------------------------------------------------------

std::vector<std::unique_ptr<Reference>> one_of_each() {
  std::vector<std::unique_ptr<Reference>> refs;
  refs.push_back(make_constant({0.009}));
  refs.push_back(make_steps({0.008, {{0.5, 0.01}, {1.5, 0.009}}}));
  refs.push_back(make_sine({0.009, 0.001, 0.7, 0.3}));
  refs.push_back(make_square({0.009, 0.001, 0.3, 0.4}));
  refs.push_back(make_trapezoid({0.008, 0.002, 0.1, 0.2, 0.3, 0.2, 1.0}));
  refs.push_back(make_ramp({0.008, 0.001, 0.2, 1.2}));
  refs.push_back(make_chirp({0.009, 0.001, 0.5, 5.0, 2.0, true}));
  refs.push_back(make_prbs({0.009, 0.001, 0.01, 20, 7}));
  return refs;
}

TEST(ReferenceCommon, CloneNegativeTimeAndPurity) {
  for (const auto& r : one_of_each()) {
    SCOPED_TRACE(r->type());
    const auto c = r->clone();
    EXPECT_EQ(c->type(), r->type());
    EXPECT_EQ(c->piecewise_constant(), r->piecewise_constant());
    EXPECT_EQ(r->value(-2.0), r->value(0.0));
    EXPECT_TRUE(std::isnan(r->value(kNan)));
    for (double t = 0.0; t < 3.0; t += 0.0123) {
      const double v = r->value(t);
      EXPECT_EQ(c->value(t), v);
      EXPECT_EQ(r->value(t), v);  // same t, same value
    }
  }
}

TEST(ReferenceCommon, ValueDoesNotAllocate) {
  const auto refs = one_of_each();
  double sink = 0.0;
  const long before = maglev::test::allocations();
  for (const auto& r : refs) {
    for (int k = 0; k < 5000; ++k) sink += r->value(0.001 * k);
  }
  EXPECT_EQ(maglev::test::allocations() - before, 0);
  EXPECT_TRUE(std::isfinite(sink));
  // The counter itself works.
  const long before_clone = maglev::test::allocations();
  const auto c = refs.front()->clone();
  EXPECT_GE(maglev::test::allocations() - before_clone, 1);
}

}  // namespace
}  // namespace maglev::control
