// Metrics over a recorded trace (names as in the experiment document, EXPERIMENT.md) and a
// step_info with python-control's definitions.
#pragma once

#include "maglev/control/types.h"

#include <cstdint>
#include <limits>
#include <optional>
#include <span>

namespace maglev::control {

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// python-control step_info: response y(t) to a step starting at t[0] from y[0].
//  steady_state_value = y_final (given, or the mean of the last 5 % of the samples, at least one)
//  rise_time_s: from the first crossing of 10 % to the first crossing of 90 % of the way from y[0]
//               to y_final (linear interpolation between samples); NaN if 90 % is never reached
//  settling_time_s: time (from t[0]) after which |y − y_final| stays within 2 % of |y_final − y[0]|
//               (the exit from the band is interpolated linearly between the last sample outside
//               and the next one; NaN when the last sample is outside)
//  overshoot_pct: 100·max(0, (peak − y_final)/(y_final − y[0])), peak in the direction of the step
//  undershoot_pct: 100·max(0, −(min in the opposite direction − y[0])/(y_final − y[0]))
//  peak: the value of y furthest from y[0] in the step's direction (the first such sample);
//  peak_time_s: its time (from t[0]).
// Every field is NaN when y_final == y[0] (no step), y[0] or y_final is not finite, or fewer than 2
// samples. Throws ParameterError when t_s and y differ in length, settling_threshold is not in
// (0, 1) or not 0 ≤ rise_low < rise_high ≤ 1.
struct StepInfo {
  double rise_time_s = kNaN;
  double settling_time_s = kNaN;
  double overshoot_pct = kNaN;
  double undershoot_pct = kNaN;
  double peak = kNaN;
  double peak_time_s = kNaN;
  double steady_state_value = kNaN;
};
StepInfo step_info(std::span<const double> t_s, std::span<const double> y,
                   std::optional<double> y_final = std::nullopt,
                   double settling_threshold = 0.02, double rise_low = 0.1, double rise_high = 0.9);

// Columns of a trace that the metrics read. All spans have the same length N ≥ 1 and t_s is
// strictly increasing with a uniform sample time. Empty optional columns are absent.
struct TraceColumns {
  std::span<const double> t_s;
  std::span<const double> reference_m;
  std::span<const double> gap_m;            // true gap (measured gap on a physical rig)
  std::span<const double> measured_gap_m;   // what the controller saw
  std::span<const double> command;          // in the preset's input unit
  std::span<const std::uint8_t> saturated;  // 1 where the command was clamped (may be empty)
  std::span<const double> current_A;           // true coil current (may be empty)
  std::span<const double> current_estimate_A;  // controller's estimate (may be empty)
};

struct MetricsOptions {
  // Only samples with window_start_s ≤ t ≤ window_end_s count (defaults: the whole trace).
  double window_start_s = -std::numeric_limits<double>::infinity();
  double window_end_s = std::numeric_limits<double>::infinity();
  double settling_threshold = 0.02;
};

// Every metric of EXPERIMENT.md. Error e = reference − gap (true gap).
//  mae_m = mean|e|, rmse_m = sqrt(mean e²), iae = Σ|e|·Ts (m·s), ise = Σ e²·Ts (m²·s),
//  error_std_m = ε_e of seed 000, eq. 21: sqrt(mean((r − y_measured)²)), as the paper computed
//               it from the measured position,
//  command_rms = ε_u of seed 000, eq. 22: sqrt(mean u²), in the preset's input unit,
//  saturation_fraction = share of samples whose command was clamped (0 without that column),
//  step metrics (overshoot_pct, rise_time_s, settling_time_s) by step_info on the true gap over
//  the analysis segment: the first piece of constant reference that follows a change of the
//  reference (a change between the sample before the window and its first sample counts), or the
//  whole window when the reference never changes (then the target is that constant); the
//  response's final value is the mean of the last 5 % of the segment; NaN when the reference is
//  not piecewise constant (segment shorter than 2 samples) or the step is zero (no change and the
//  gap starts at the target, or the response ends where it started).
//  "5 %" of n samples is ceil(n/20) samples, so at least one. iae and ise are NaN for N = 1.
//  steady_state_error_m = r − mean(y) over the last 5 % of the window (reference at the end).
//  current_estimate_mae_A = mean|î − i| where both current columns are present.
// contact_events and slip_events are filled in by the loop from the plant, not here.
struct Metrics {
  double mae_m = kNaN, rmse_m = kNaN, error_std_m = kNaN, command_rms = kNaN;
  double iae = kNaN, ise = kNaN;
  double overshoot_pct = kNaN, rise_time_s = kNaN, settling_time_s = kNaN;
  double steady_state_error_m = kNaN;
  double saturation_fraction = 0.0;
  std::optional<double> current_estimate_mae_A;
  long contact_events = 0;
  long slip_events = 0;
};
// Throws ParameterError for columns of different lengths (an optional column may be empty), an
// empty trace, t_s not finite and strictly increasing, an empty window (or a NaN bound) or a
// settling_threshold not in (0, 1).
Metrics compute_metrics(const TraceColumns& trace, const MetricsOptions& options = {});

}  // namespace maglev::control
