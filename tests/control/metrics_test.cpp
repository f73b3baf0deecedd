// Tests of step_info and compute_metrics (metrics.h) against analytic responses and hand-made
// traces with known answers.
#include "maglev/control/metrics.h"
#include "maglev/control/reference.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

namespace maglev::control {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kInf = std::numeric_limits<double>::infinity();

template <typename F>
void expect_parameter_error(F call, const std::vector<std::string>& parts) {
  try {
    call();
    ADD_FAILURE() << "no ParameterError; expected one mentioning " << parts.front();
  } catch (const ParameterError& e) {
    const std::string msg = e.what();
    for (const auto& part : parts) {
      EXPECT_NE(msg.find(part), std::string::npos) << "message \"" << msg << "\" lacks \"" << part
                                                   << "\"";
    }
  }
}

std::vector<double> uniform_times(std::size_t n, double ts, double t0 = 0.0) {
  std::vector<double> t(n);
  for (std::size_t k = 0; k < n; ++k) t[k] = t0 + static_cast<double>(k) * ts;
  return t;
}

// y = 1 − e^(−t/τ)
std::vector<double> first_order(const std::vector<double>& t, double tau, double t0 = 0.0) {
  std::vector<double> y(t.size());
  for (std::size_t k = 0; k < t.size(); ++k) y[k] = -std::expm1(-(t[k] - t0) / tau);
  return y;
}

// Unit step response of ωn²/(s² + 2ζωn s + ωn²), 0 < ζ < 1.
std::vector<double> second_order(const std::vector<double>& t, double zeta, double wn) {
  const double wd = wn * std::sqrt(1.0 - zeta * zeta);
  const double phi = std::acos(zeta);
  std::vector<double> y(t.size());
  for (std::size_t k = 0; k < t.size(); ++k) {
    y[k] = 1.0 - std::exp(-zeta * wn * t[k]) / std::sqrt(1.0 - zeta * zeta) *
                     std::sin(wd * t[k] + phi);
  }
  return y;
}

// ---- step_info --------------------------------------------------------------------------------

// Sampling: dt = τ/1000; linear interpolation of a crossing errs by at most dt²·|y''|/(8|y'|)
// = dt²/(8τ) ≈ 1.3e-9 s here, so 1e-7 s is a generous tolerance.
TEST(StepInfo, FirstOrderResponse) {
  const double tau = 0.1;
  const auto t = uniform_times(30001, 1e-4);  // 30 τ
  const auto y = first_order(t, tau);
  const StepInfo s = step_info(t, y);
  EXPECT_NEAR(s.steady_state_value, 1.0, 1e-12);
  EXPECT_NEAR(s.rise_time_s, tau * std::log(9.0), 1e-7);
  EXPECT_NEAR(s.settling_time_s, tau * std::log(50.0), 1e-7);
  EXPECT_NEAR(s.overshoot_pct, 0.0, 1e-9);
  EXPECT_EQ(s.undershoot_pct, 0.0);
  EXPECT_NEAR(s.peak, 1.0, 1e-12);
  // Monotone: the furthest sample is at the end (within the last 0.02 s, 1 − e^(−t/τ) moves by
  // less than an ulp per sample, so the first sample at the maximum may be a little earlier).
  EXPECT_NEAR(s.peak_time_s, 3.0, 0.03);

  // Same response with a given y_final and a clock that does not start at 0.
  const auto t_late = uniform_times(30001, 1e-4, 5.0);
  const auto y_late = first_order(t_late, tau, 5.0);
  const StepInfo s2 = step_info(t_late, y_late, 1.0);
  EXPECT_EQ(s2.steady_state_value, 1.0);
  EXPECT_NEAR(s2.rise_time_s, tau * std::log(9.0), 1e-7);
  EXPECT_NEAR(s2.settling_time_s, tau * std::log(50.0), 1e-7);
  EXPECT_NEAR(s2.peak_time_s, 3.0, 0.03);

  // A 5 % band: settles at τ·ln 20.
  const StepInfo s5 = step_info(t, y, 1.0, 0.05);
  EXPECT_NEAR(s5.settling_time_s, tau * std::log(20.0), 1e-7);
}

// ζ = 0.5, ωn = 10: overshoot 100·exp(−πζ/√(1−ζ²)) = 16.303 %, peak at π/ωd = 0.36276 s. The peak
// is a sample: its time errs by ≤ dt/2 = 5e-5 s, its value by ≤ ωd²·dt²/8·(peak−1)-ish ≈ 1e-8.
TEST(StepInfo, UnderdampedSecondOrder) {
  const double zeta = 0.5, wn = 10.0;
  const double wd = wn * std::sqrt(1.0 - zeta * zeta);
  const auto t = uniform_times(50001, 1e-4);  // 5 s; the tail is within 1e-10 of 1
  const auto y = second_order(t, zeta, wn);
  const StepInfo s = step_info(t, y);
  const double os = 100.0 * std::exp(-kPi * zeta / std::sqrt(1.0 - zeta * zeta));
  EXPECT_NEAR(os, 16.303, 1e-3);
  EXPECT_NEAR(s.overshoot_pct, os, 1e-5);
  EXPECT_NEAR(s.peak_time_s, kPi / wd, 5e-5 + 1e-12);
  EXPECT_NEAR(s.peak, 1.0 + os / 100.0, 1e-7);
  EXPECT_EQ(s.undershoot_pct, 0.0);
  // The 2 % band is left for good at most when the envelope e^(−ζωn t)/√(1−ζ²) enters it, and not
  // earlier than half an oscillation before that.
  const double envelope_time = std::log(1.0 / (0.02 * std::sqrt(1.0 - zeta * zeta))) / (zeta * wn);
  EXPECT_LE(s.settling_time_s, envelope_time);
  EXPECT_GE(s.settling_time_s, envelope_time - kPi / wd);
  EXPECT_GT(s.rise_time_s, 0.0);
  EXPECT_LT(s.rise_time_s, s.peak_time_s);
}

TEST(StepInfo, DownwardSteps) {
  const double tau = 0.1;
  const auto t = uniform_times(30001, 1e-4);
  auto y = first_order(t, tau);
  for (double& v : y) v = 1.0 - 0.5 * v;  // 1 → 0.5
  const StepInfo s = step_info(t, y);
  EXPECT_NEAR(s.steady_state_value, 0.5, 1e-12);
  EXPECT_NEAR(s.rise_time_s, tau * std::log(9.0), 1e-7);
  EXPECT_NEAR(s.settling_time_s, tau * std::log(50.0), 1e-7);
  EXPECT_NEAR(s.overshoot_pct, 0.0, 1e-9);
  EXPECT_NEAR(s.peak, 0.5, 1e-12);

  // Underdamped from 2 down to 1: the overshoot is below the final value.
  const auto t2 = uniform_times(50001, 1e-4);
  auto y2 = second_order(t2, 0.5, 10.0);
  for (double& v : y2) v = 2.0 - v;
  const StepInfo s2 = step_info(t2, y2);
  const double os = 100.0 * std::exp(-kPi * 0.5 / std::sqrt(0.75));
  EXPECT_NEAR(s2.overshoot_pct, os, 1e-5);
  EXPECT_NEAR(s2.peak, 1.0 - os / 100.0, 1e-7);
  EXPECT_NEAR(s2.peak_time_s, kPi / (10.0 * std::sqrt(0.75)), 5e-5 + 1e-12);
}

TEST(StepInfo, HandMadeSamplesWithUndershoot) {
  const std::vector<double> t = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9};
  const std::vector<double> y = {0, -0.2, 0.3, 0.8, 1, 1, 1, 1, 1, 1};
  const StepInfo s = step_info(t, y);  // y_final = mean of the last ceil(10/20) = 1 sample = 1
  EXPECT_EQ(s.steady_state_value, 1.0);
  EXPECT_NEAR(s.undershoot_pct, 20.0, 1e-12);
  // 10 % between t = 1 (−0.2) and 2 (0.3): 1.6; 90 % between 3 (0.8) and 4 (1): 3.5.
  EXPECT_NEAR(s.rise_time_s, 3.5 - 1.6, 1e-12);
  // Last sample outside the ±0.02 band is t = 3 (0.8); it enters at 0.98, 90 % of the way to 4.
  EXPECT_NEAR(s.settling_time_s, 3.9, 1e-12);
  EXPECT_EQ(s.peak, 1.0);
  EXPECT_EQ(s.peak_time_s, 4.0);  // the first sample at the peak
  EXPECT_EQ(s.overshoot_pct, 0.0);
}

TEST(StepInfo, NotSettledOrNotRisen) {
  const std::vector<double> t = {0, 1, 2, 3, 4};
  const StepInfo osc = step_info(t, std::vector<double>{0, 1, 0.5, 1.5, 0.5}, 1.0);
  EXPECT_TRUE(std::isnan(osc.settling_time_s));  // the last sample is outside the band
  EXPECT_NEAR(osc.rise_time_s, 0.9 - 0.1, 1e-12);
  EXPECT_NEAR(osc.overshoot_pct, 50.0, 1e-12);
  EXPECT_EQ(osc.peak_time_s, 3.0);

  const StepInfo slow = step_info(t, std::vector<double>{0, 0.1, 0.2, 0.3, 0.5}, 1.0);
  EXPECT_TRUE(std::isnan(slow.rise_time_s));  // 90 % never reached
  EXPECT_TRUE(std::isnan(slow.settling_time_s));
  EXPECT_EQ(slow.overshoot_pct, 0.0);

  // Into the band at the second sample: the entry at 0.98 is interpolated between t = 0 and 1.
  const StepInfo quick = step_info(t, std::vector<double>{0, 0.99, 1, 1, 1});
  EXPECT_NEAR(quick.settling_time_s, 0.98 / 0.99, 1e-12);
  EXPECT_NEAR(quick.rise_time_s, (0.9 - 0.1) / 0.99, 1e-12);
}

void expect_all_nan(const StepInfo& s) {
  EXPECT_TRUE(std::isnan(s.rise_time_s));
  EXPECT_TRUE(std::isnan(s.settling_time_s));
  EXPECT_TRUE(std::isnan(s.overshoot_pct));
  EXPECT_TRUE(std::isnan(s.undershoot_pct));
  EXPECT_TRUE(std::isnan(s.peak));
  EXPECT_TRUE(std::isnan(s.peak_time_s));
  EXPECT_TRUE(std::isnan(s.steady_state_value));
}

TEST(StepInfo, NoStepGivesNaN) {
  const auto t = uniform_times(100, 0.01);
  // 0.1 repeated: a naive mean of the tail is not exactly 0.1, but this is still no step.
  expect_all_nan(step_info(t, std::vector<double>(100, 0.1)));
  std::vector<double> y(100, 0.3);
  y[50] = 0.7;
  expect_all_nan(step_info(t, y, 0.3));  // y_final == y[0]
  expect_all_nan(step_info(std::vector<double>{0.0}, std::vector<double>{1.0}, 2.0));
  expect_all_nan(step_info(std::vector<double>{}, std::vector<double>{}));
  expect_all_nan(step_info(std::vector<double>{0, 1}, std::vector<double>{0, 1},
                           std::numeric_limits<double>::quiet_NaN()));
}

TEST(StepInfo, Errors) {
  const std::vector<double> t = {0, 1, 2}, y = {0, 1};
  expect_parameter_error([&] { step_info(t, y); }, {"y has 2", "t_s has 3"});
  const std::vector<double> y3 = {0, 1, 1};
  expect_parameter_error([&] { step_info(t, y3, std::nullopt, 0.0); }, {"settling_threshold = 0"});
  expect_parameter_error([&] { step_info(t, y3, std::nullopt, 0.02, 0.9, 0.1); },
                         {"rise_low = 0.9", "rise_high = 0.1"});
}

// ---- compute_metrics --------------------------------------------------------------------------

// A trace owning its columns; columns() gives the spans.
struct Trace {
  std::vector<double> t, r, y, ym, u, i, i_hat;
  std::vector<std::uint8_t> sat;
  explicit Trace(std::size_t n, double ts = 1e-3)
      : t(uniform_times(n, ts)), r(n, 0.0), y(n, 0.0), ym(n, 0.0), u(n, 0.0) {}
  TraceColumns columns() const { return {t, r, y, ym, u, sat, i, i_hat}; }
  void set_gap(std::size_t k, double v) { y[k] = ym[k] = v; }
};

void expect_no_step_metrics(const Metrics& m) {
  EXPECT_TRUE(std::isnan(m.overshoot_pct));
  EXPECT_TRUE(std::isnan(m.rise_time_s));
  EXPECT_TRUE(std::isnan(m.settling_time_s));
}

TEST(Metrics, ConstantErrorOfOneMillimetre) {
  const std::size_t n = 1000;
  const double ts = 1e-3;
  Trace tr(n, ts);
  for (std::size_t k = 0; k < n; ++k) {
    tr.r[k] = 0.009;
    tr.set_gap(k, 0.008);
  }
  const Metrics m = compute_metrics(tr.columns());
  EXPECT_NEAR(m.mae_m, 1e-3, 1e-15);
  EXPECT_NEAR(m.rmse_m, 1e-3, 1e-15);
  EXPECT_NEAR(m.error_std_m, 1e-3, 1e-15);
  EXPECT_NEAR(m.iae, 1e-3 * static_cast<double>(n) * ts, 1e-15);
  EXPECT_NEAR(m.ise, 1e-6 * static_cast<double>(n) * ts, 1e-18);
  EXPECT_NEAR(m.steady_state_error_m, 1e-3, 1e-15);
  EXPECT_EQ(m.command_rms, 0.0);
  EXPECT_EQ(m.saturation_fraction, 0.0);
  EXPECT_FALSE(m.current_estimate_mae_A.has_value());
  EXPECT_EQ(m.contact_events, 0);
  EXPECT_EQ(m.slip_events, 0);
  // The reference never changes and the gap never moves: no step to measure.
  expect_no_step_metrics(m);
}

TEST(Metrics, SinusoidalErrorOverWholePeriods) {
  const double a = 2e-4;
  const std::size_t per_period = 1000, n = 4 * per_period;
  Trace tr(n);
  for (std::size_t k = 0; k < n; ++k) {
    const double e = a * std::sin(2.0 * kPi * static_cast<double>(k) / per_period);
    tr.r[k] = 0.009 + e;
    tr.set_gap(k, 0.009);
  }
  const Metrics m = compute_metrics(tr.columns());
  EXPECT_NEAR(m.rmse_m, a / std::sqrt(2.0), 1e-12 * a);
  EXPECT_NEAR(m.error_std_m, a / std::sqrt(2.0), 1e-12 * a);
  // Σ|sin| over a sampled period differs from the integral by O(1/N²).
  EXPECT_NEAR(m.mae_m, 2.0 * a / kPi, 1e-5 * a);
  EXPECT_NEAR(m.iae, m.mae_m * static_cast<double>(n) * 1e-3, 1e-15);
  EXPECT_NEAR(m.ise, a * a / 2.0 * static_cast<double>(n) * 1e-3, 1e-12 * a * a);
  expect_no_step_metrics(m);  // a sine reference is not piecewise constant
}

TEST(Metrics, CommandRms) {
  Trace tr(1000);
  for (double& u : tr.u) u = 2.5;
  EXPECT_NEAR(compute_metrics(tr.columns()).command_rms, 2.5, 1e-14);
  for (std::size_t k = 0; k < tr.u.size(); ++k) tr.u[k] = (k % 2 == 0) ? -3.0 : 3.0;
  EXPECT_NEAR(compute_metrics(tr.columns()).command_rms, 3.0, 1e-14);
  for (std::size_t k = 0; k < tr.u.size(); ++k) {
    tr.u[k] = 4.0 * std::sin(2.0 * kPi * static_cast<double>(k) / 100.0);
  }
  EXPECT_NEAR(compute_metrics(tr.columns()).command_rms, 4.0 / std::sqrt(2.0), 1e-12);
}

TEST(Metrics, SaturationFraction) {
  Trace tr(1000);
  tr.sat.assign(1000, 0);
  for (std::size_t k = 0; k < 1000; k += 4) tr.sat[k] = 1;
  EXPECT_DOUBLE_EQ(compute_metrics(tr.columns()).saturation_fraction, 0.25);
  // Only the first 100 samples (t ≤ 0.0995) clamped, window [0, 0.1995] holds 200 samples.
  tr.sat.assign(1000, 0);
  for (std::size_t k = 0; k < 100; ++k) tr.sat[k] = 1;
  MetricsOptions w;
  w.window_end_s = 0.1995;
  EXPECT_DOUBLE_EQ(compute_metrics(tr.columns(), w).saturation_fraction, 0.5);
  EXPECT_DOUBLE_EQ(compute_metrics(tr.columns()).saturation_fraction, 0.1);
}

// The steps reference (8 mm, then 10 mm at 1 s, then 9 mm at 2.5 s) with a clean first-order
// response of τ = 0.1 s: step metrics are those of the first step only. dt = 1 ms = τ/100, so
// interpolated crossings err by ≤ dt²/(8τ) ≈ 1.3e-6 s.
struct TwoStepTrace {
  static constexpr double tau = 0.1;
  Trace tr{4001};
  TwoStepTrace() {
    const auto ref = make_steps({0.008, {{1.0, 0.010}, {2.5, 0.009}}});
    double y = 0.008, t_last = 0.0, y_last = 0.008, r_last = 0.008;
    for (std::size_t k = 0; k < tr.t.size(); ++k) {
      const double t = tr.t[k];
      tr.r[k] = ref->value(t);
      if (tr.r[k] != r_last) {  // the response to each new reference starts where it was
        y_last = y;
        t_last = t;
        r_last = tr.r[k];
      }
      y = r_last + (y_last - r_last) * std::exp(-(t - t_last) / tau);
      tr.set_gap(k, y);
    }
  }
};

TEST(Metrics, StepsReferenceWithFirstOrderResponse) {
  const TwoStepTrace s;
  const Metrics m = compute_metrics(s.tr.columns());
  EXPECT_NEAR(m.rise_time_s, s.tau * std::log(9.0), 5e-6);
  EXPECT_NEAR(m.settling_time_s, s.tau * std::log(50.0), 5e-6);
  EXPECT_NEAR(m.overshoot_pct, 0.0, 1e-4);
  // r − mean(y) over the last ceil(4001/20) = 201 samples (3.8 s … 4 s), 13…15 τ after the step
  // down to 9 mm, which started from 10 mm (to within 2 mm·e^(−15)).
  double tail = 0.0;
  for (int j = 0; j <= 200; ++j) tail += 1e-3 * std::exp(-(1.3 + 1e-3 * j) / s.tau);
  EXPECT_NEAR(m.steady_state_error_m, -tail / 201.0, 1e-14);
  EXPECT_GT(-m.steady_state_error_m, 1e-10);
}

TEST(Metrics, WindowSelectsTheStepAndExcludesSamples) {
  const TwoStepTrace s;
  // From the second step on: a change into the window's first sample counts.
  MetricsOptions w;
  w.window_start_s = 2.5;
  const Metrics m = compute_metrics(s.tr.columns(), w);
  EXPECT_NEAR(m.rise_time_s, s.tau * std::log(9.0), 5e-6);
  EXPECT_NEAR(m.settling_time_s, s.tau * std::log(50.0), 5e-6);
  EXPECT_NEAR(m.overshoot_pct, 0.0, 1e-4);

  // Error only before 1 s (2 mm for 1000 samples); a window after it sees none of it.
  const Metrics all = compute_metrics(s.tr.columns());
  MetricsOptions before;
  before.window_end_s = 0.9995;
  const Metrics b = compute_metrics(s.tr.columns(), before);
  EXPECT_NEAR(b.mae_m, 0.0, 1e-15);  // reference and gap both 8 mm
  EXPECT_EQ(b.iae, 0.0);
  expect_no_step_metrics(b);          // constant reference, gap at it: no step
  MetricsOptions late;
  late.window_start_s = 2.0;
  late.window_end_s = 2.4995;
  const Metrics l = compute_metrics(s.tr.columns(), late);
  EXPECT_LT(l.mae_m, 1e-3 * 1e-3);  // settled at 10 mm (error < 2e-3·e^(−10))
  EXPECT_GT(all.mae_m, l.mae_m);
  EXPECT_NEAR(l.iae, l.mae_m * 500 * 1e-3, 1e-18);  // 500 samples in the window
}

TEST(Metrics, ConstantReferenceWholeWindowIsTheSegment) {
  // Reference 8 mm throughout, ball released at 9 mm, first-order approach: the whole window.
  Trace tr(3001);
  const double tau = 0.05;
  for (std::size_t k = 0; k < tr.t.size(); ++k) {
    tr.r[k] = 0.008;
    tr.set_gap(k, 0.008 + 0.001 * std::exp(-tr.t[k] / tau));
  }
  const Metrics m = compute_metrics(tr.columns());
  EXPECT_NEAR(m.rise_time_s, tau * std::log(9.0), 1e-5);
  EXPECT_NEAR(m.settling_time_s, tau * std::log(50.0), 1e-5);
  EXPECT_NEAR(m.overshoot_pct, 0.0, 1e-6);
}

TEST(Metrics, SineReferenceHasNoStepMetrics) {
  const auto ref = make_sine({0.009, 0.001, 1.0, 0.0});
  Trace tr(5000);
  for (std::size_t k = 0; k < tr.t.size(); ++k) {
    tr.r[k] = ref->value(tr.t[k]);
    tr.set_gap(k, ref->value(tr.t[k] - 0.01));  // lags by 10 ms
  }
  const Metrics m = compute_metrics(tr.columns());
  expect_no_step_metrics(m);
  EXPECT_GT(m.rmse_m, 0.0);
  EXPECT_TRUE(std::isfinite(m.steady_state_error_m));
}

TEST(Metrics, MeasuredAndTrueGapDiffer) {
  Trace tr(500);
  for (std::size_t k = 0; k < tr.t.size(); ++k) {
    tr.r[k] = 0.009;
    tr.y[k] = 0.008;   // true: 1 mm error
    tr.ym[k] = 0.006;  // measured: 3 mm error
  }
  const Metrics m = compute_metrics(tr.columns());
  EXPECT_NEAR(m.rmse_m, 1e-3, 1e-15);
  EXPECT_NEAR(m.mae_m, 1e-3, 1e-15);
  EXPECT_NEAR(m.error_std_m, 3e-3, 1e-15);
  EXPECT_NEAR(m.steady_state_error_m, 1e-3, 1e-15);  // on the true gap
}

TEST(Metrics, CurrentEstimateMae) {
  Trace tr(100);
  tr.i.assign(100, 1.5);
  tr.i_hat.resize(100);
  for (std::size_t k = 0; k < 100; ++k) tr.i_hat[k] = 1.5 + ((k % 2 == 0) ? 0.1 : -0.1);
  const Metrics m = compute_metrics(tr.columns());
  ASSERT_TRUE(m.current_estimate_mae_A.has_value());
  EXPECT_NEAR(*m.current_estimate_mae_A, 0.1, 1e-14);
  tr.i_hat.clear();  // only the true current: no estimate to compare
  EXPECT_FALSE(compute_metrics(tr.columns()).current_estimate_mae_A.has_value());
}

TEST(Metrics, SingleSample) {
  Trace tr(1);
  tr.r[0] = 0.009;
  tr.set_gap(0, 0.0085);
  tr.u[0] = -2.0;
  const Metrics m = compute_metrics(tr.columns());
  EXPECT_NEAR(m.mae_m, 5e-4, 1e-15);
  EXPECT_EQ(m.command_rms, 2.0);
  EXPECT_TRUE(std::isnan(m.iae));  // no sample time
  EXPECT_TRUE(std::isnan(m.ise));
  EXPECT_NEAR(m.steady_state_error_m, 5e-4, 1e-15);
  expect_no_step_metrics(m);
}

TEST(Metrics, Errors) {
  Trace empty(0);
  expect_parameter_error([&] { compute_metrics(empty.columns()); }, {"t_s", "empty"});

  Trace tr(10);
  tr.r.pop_back();
  expect_parameter_error([&] { compute_metrics(tr.columns()); }, {"reference_m has 9", "t_s has 10"});
  tr.r.push_back(0.0);
  tr.y.pop_back();
  expect_parameter_error([&] { compute_metrics(tr.columns()); }, {"gap_m has 9"});
  tr.y.push_back(0.0);
  tr.ym.push_back(0.0);
  expect_parameter_error([&] { compute_metrics(tr.columns()); }, {"measured_gap_m has 11"});
  tr.ym.pop_back();
  tr.u.clear();
  expect_parameter_error([&] { compute_metrics(tr.columns()); }, {"command has 0"});
  tr.u.assign(10, 0.0);
  tr.sat.assign(3, 0);
  expect_parameter_error([&] { compute_metrics(tr.columns()); }, {"saturated has 3"});
  tr.sat.clear();
  tr.i.assign(4, 0.0);
  expect_parameter_error([&] { compute_metrics(tr.columns()); }, {"current_A has 4"});
  tr.i.clear();
  tr.i_hat.assign(11, 0.0);
  expect_parameter_error([&] { compute_metrics(tr.columns()); }, {"current_estimate_A has 11"});
  tr.i_hat.clear();
  EXPECT_NO_THROW(compute_metrics(tr.columns()));

  MetricsOptions w;
  w.window_start_s = 1.0;  // the trace ends at 0.009 s
  expect_parameter_error([&] { compute_metrics(tr.columns(), w); },
                         {"window_start_s = 1", "no sample"});
  w.window_start_s = 0.0055;
  w.window_end_s = 0.0059;  // between two samples
  expect_parameter_error([&] { compute_metrics(tr.columns(), w); }, {"window_end_s = 0.0059"});
  w.window_start_s = 0.005;
  w.window_end_s = 0.002;
  expect_parameter_error([&] { compute_metrics(tr.columns(), w); }, {"window_start_s"});
  w = {};
  w.window_end_s = std::numeric_limits<double>::quiet_NaN();
  expect_parameter_error([&] { compute_metrics(tr.columns(), w); }, {"window_end_s = nan"});
  w = {};
  w.settling_threshold = 1.5;
  expect_parameter_error([&] { compute_metrics(tr.columns(), w); }, {"settling_threshold = 1.5"});
  w = {};
  w.window_start_s = -kInf;
  w.window_end_s = kInf;
  EXPECT_NO_THROW(compute_metrics(tr.columns(), w));

  tr.t[5] = tr.t[4];
  expect_parameter_error([&] { compute_metrics(tr.columns()); }, {"t_s[5]", "increasing"});
}

}  // namespace
}  // namespace maglev::control
