// Metrics over a recorded trace (EXPERIMENT.md names; ε_e and ε_u of PLANTS.md eqs. 21–22) and a
// step_info with python-control's definitions (interpolated crossings; see metrics.h).
#include "maglev/control/metrics.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <string>

namespace maglev::control {
namespace {

std::string format_number(double v) {
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, res.ptr);
}

// "5 %" of n samples: ceil(n/20), at least one for n ≥ 1.
std::size_t tail_count(std::size_t n) { return (n + 19) / 20; }

// Mean of v[first, last), shifted by the last sample so that a constant run gives that constant
// exactly (a plain Σ/n of 0.1, 0.1, 0.1 is not 0.1).
double shifted_mean(std::span<const double> v, std::size_t first, std::size_t last) {
  const double anchor = v[last - 1];
  double sum = 0.0;
  for (std::size_t i = first; i < last; ++i) sum += v[i] - anchor;
  return anchor + sum / static_cast<double>(last - first);
}

// Time at which the normalized progress p = (y − y0)/(yf − y0) first reaches `level`,
// interpolated linearly between samples; NaN if it never does.
double first_crossing(std::span<const double> t, std::span<const double> y, double y0, double dy,
                      double level) {
  double p_prev = 0.0;
  for (std::size_t i = 0; i < y.size(); ++i) {
    const double p = (y[i] - y0) / dy;
    if (p >= level) {
      if (i == 0 || !(p > p_prev)) return t[i];
      return t[i - 1] + (level - p_prev) / (p - p_prev) * (t[i] - t[i - 1]);
    }
    p_prev = p;
  }
  return kNaN;
}

}  // namespace

StepInfo step_info(std::span<const double> t_s, std::span<const double> y,
                   std::optional<double> y_final, double settling_threshold, double rise_low,
                   double rise_high) {
  if (t_s.size() != y.size()) {
    throw ParameterError("y has " + std::to_string(y.size()) + " samples, t_s has " +
                         std::to_string(t_s.size()) + ": both must have the same length");
  }
  if (!(settling_threshold > 0.0 && settling_threshold < 1.0)) {
    throw ParameterError("settling_threshold = " + format_number(settling_threshold) +
                         ": must be a number with 0 < settling_threshold < 1");
  }
  if (!(rise_low >= 0.0 && rise_low < rise_high && rise_high <= 1.0)) {
    throw ParameterError("rise_low = " + format_number(rise_low) +
                         ", rise_high = " + format_number(rise_high) +
                         ": must satisfy 0 <= rise_low < rise_high <= 1");
  }
  StepInfo info;
  const std::size_t n = y.size();
  if (n < 2) return info;
  const double y0 = y[0];
  const double yf = y_final ? *y_final : shifted_mean(y, n - tail_count(n), n);
  if (!std::isfinite(y0) || !std::isfinite(yf) || yf == y0) return info;
  const double dy = yf - y0;
  const double sign = dy > 0.0 ? 1.0 : -1.0;
  const double t0 = t_s[0];

  info.steady_state_value = yf;

  const double t_low = first_crossing(t_s, y, y0, dy, rise_low);
  const double t_high = first_crossing(t_s, y, y0, dy, rise_high);
  info.rise_time_s = t_high - t_low;  // NaN if either level is never reached

  const double band = settling_threshold * std::abs(dy);
  std::size_t last_out = n;  // n: no sample outside the band
  for (std::size_t i = n; i-- > 0;) {
    if (std::abs(y[i] - yf) > band) {
      last_out = i;
      break;
    }
  }
  if (last_out == n) {
    info.settling_time_s = 0.0;
  } else if (last_out + 1 < n) {
    const std::size_t i = last_out;
    const double edge = y[i] > yf ? yf + band : yf - band;
    const double frac = (y[i] - edge) / (y[i] - y[i + 1]);
    info.settling_time_s = t_s[i] + frac * (t_s[i + 1] - t_s[i]) - t0;
  }  // else: still outside at the last sample, NaN

  std::size_t peak_index = 0;
  double peak_excursion = 0.0;  // sign·(y − y0) at the peak
  double min_progress = 0.0;    // min of (y − y0)/dy
  for (std::size_t i = 0; i < n; ++i) {
    const double excursion = sign * (y[i] - y0);
    if (excursion > peak_excursion) {
      peak_excursion = excursion;
      peak_index = i;
    }
    min_progress = std::min(min_progress, (y[i] - y0) / dy);
  }
  info.peak = y[peak_index];
  info.peak_time_s = t_s[peak_index] - t0;
  info.overshoot_pct = 100.0 * std::max(0.0, (info.peak - yf) / dy);
  info.undershoot_pct = 100.0 * std::max(0.0, -min_progress);
  return info;
}

Metrics compute_metrics(const TraceColumns& trace, const MetricsOptions& options) {
  const std::size_t n_all = trace.t_s.size();
  if (n_all == 0) throw ParameterError("t_s is empty: a trace needs at least one sample");
  const auto require_length = [n_all](const char* name, std::size_t size, bool optional) {
    if (size == n_all || (optional && size == 0)) return;
    throw ParameterError(std::string(name) + " has " + std::to_string(size) + " samples, t_s has " +
                         std::to_string(n_all) + ": every column must have the length of t_s" +
                         (optional ? " (or be empty)" : ""));
  };
  require_length("reference_m", trace.reference_m.size(), false);
  require_length("gap_m", trace.gap_m.size(), false);
  require_length("measured_gap_m", trace.measured_gap_m.size(), false);
  require_length("command", trace.command.size(), false);
  require_length("saturated", trace.saturated.size(), true);
  require_length("current_A", trace.current_A.size(), true);
  require_length("current_estimate_A", trace.current_estimate_A.size(), true);

  const auto& t = trace.t_s;
  for (std::size_t i = 0; i < n_all; ++i) {
    if (!std::isfinite(t[i])) {
      throw ParameterError("t_s[" + std::to_string(i) + "] = " + format_number(t[i]) +
                           ": must be a finite number");
    }
    if (i > 0 && !(t[i] > t[i - 1])) {
      throw ParameterError("t_s[" + std::to_string(i) + "] = " + format_number(t[i]) +
                           ": must be > t_s[" + std::to_string(i - 1) +
                           "] = " + format_number(t[i - 1]) + " (strictly increasing)");
    }
  }
  if (std::isnan(options.window_start_s) || std::isnan(options.window_end_s)) {
    throw ParameterError("window_start_s = " + format_number(options.window_start_s) +
                         ", window_end_s = " + format_number(options.window_end_s) +
                         ": must be numbers (or ±infinity)");
  }
  if (!(options.settling_threshold > 0.0 && options.settling_threshold < 1.0)) {
    throw ParameterError("settling_threshold = " + format_number(options.settling_threshold) +
                         ": must be a number with 0 < settling_threshold < 1");
  }
  const std::size_t lo = static_cast<std::size_t>(
      std::lower_bound(t.begin(), t.end(), options.window_start_s) - t.begin());
  const std::size_t hi = static_cast<std::size_t>(
      std::upper_bound(t.begin(), t.end(), options.window_end_s) - t.begin());
  if (lo >= hi) {
    throw ParameterError("window_start_s = " + format_number(options.window_start_s) +
                         ", window_end_s = " + format_number(options.window_end_s) +
                         ": the window holds no sample of the trace (t_s from " +
                         format_number(t[0]) + " to " + format_number(t[n_all - 1]) + ")");
  }
  const std::size_t n = hi - lo;
  const double count = static_cast<double>(n);
  const double ts = n_all >= 2 ? t[1] - t[0] : kNaN;

  const auto& r = trace.reference_m;
  const auto& y = trace.gap_m;
  const auto& ym = trace.measured_gap_m;
  const auto& u = trace.command;
  const bool have_sat = !trace.saturated.empty();
  const bool have_current = !trace.current_A.empty() && !trace.current_estimate_A.empty();

  double sum_abs = 0.0, sum_sq = 0.0, sum_sq_measured = 0.0, sum_u_sq = 0.0, sum_current = 0.0;
  std::size_t saturated = 0;
  for (std::size_t i = lo; i < hi; ++i) {
    const double e = r[i] - y[i];
    const double em = r[i] - ym[i];
    sum_abs += std::abs(e);
    sum_sq += e * e;
    sum_sq_measured += em * em;
    sum_u_sq += u[i] * u[i];
    if (have_sat && trace.saturated[i] != 0) ++saturated;
    if (have_current) sum_current += std::abs(trace.current_estimate_A[i] - trace.current_A[i]);
  }

  Metrics m;
  m.mae_m = sum_abs / count;
  m.rmse_m = std::sqrt(sum_sq / count);
  m.error_std_m = std::sqrt(sum_sq_measured / count);
  m.command_rms = std::sqrt(sum_u_sq / count);
  m.iae = sum_abs * ts;
  m.ise = sum_sq * ts;
  m.saturation_fraction = have_sat ? static_cast<double>(saturated) / count : 0.0;
  if (have_current) m.current_estimate_mae_A = sum_current / count;
  m.steady_state_error_m = r[hi - 1] - shifted_mean(y, hi - tail_count(n), hi);

  // Analysis segment: the first piece of constant reference after a change (a change into the
  // window's first sample counts), else the whole window with the constant as target.
  std::size_t seg_begin = hi;
  for (std::size_t k = std::max<std::size_t>(lo, 1); k < hi; ++k) {
    if (r[k] != r[k - 1]) {
      seg_begin = k;
      break;
    }
  }
  std::size_t seg_end = hi;
  double nominal_step = 0.0;
  if (seg_begin == hi) {
    seg_begin = lo;
    nominal_step = r[lo] - y[lo];
  } else {
    nominal_step = r[seg_begin] - r[seg_begin - 1];
    for (std::size_t k = seg_begin + 1; k < hi; ++k) {
      if (r[k] != r[seg_begin]) {
        seg_end = k;
        break;
      }
    }
  }
  const std::size_t seg_n = seg_end - seg_begin;
  if (seg_n >= 2 && std::isfinite(nominal_step) && nominal_step != 0.0) {
    const auto t_seg = t.subspan(seg_begin, seg_n);
    const auto y_seg = y.subspan(seg_begin, seg_n);
    const double y_final = shifted_mean(y_seg, seg_n - tail_count(seg_n), seg_n);
    const StepInfo info = step_info(t_seg, y_seg, y_final, options.settling_threshold);
    m.overshoot_pct = info.overshoot_pct;
    m.rise_time_s = info.rise_time_s;
    m.settling_time_s = info.settling_time_s;
  }
  return m;
}

}  // namespace maglev::control
