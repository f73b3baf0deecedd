// design_views(): the Bode plot and margins, pole–zero maps, predicted run and root locus of an
// experiment's controller (design_views.h, docs/controllers.md "Design views").
#include "maglev/config/design_views.h"

#include "maglev/config/experiment.h"
#include "maglev/config/issues.h"
#include "maglev/control/analysis.h"
#include "maglev/control/controller.h"
#include "maglev/control/frequency_response.h"
#include "maglev/control/linear_controller.h"
#include "maglev/control/nominal_model.h"
#include "maglev/control/reference.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace maglev::config {
namespace {

namespace ctl = maglev::control;
using ctl::ComplexVector;
using ctl::Matrix;
using ctl::StateSpace;
using ctl::TransferFunction;
using ctl::Vector;
using nlohmann::json;

constexpr long long kMaxPredictedSteps = 2'000'000;   // 2000 s at 1 ms
constexpr size_t kPredictionPoints = 2000;
constexpr Eigen::Index kMaxLoopStates = 24;   // plant and controller: the papers' loops have at most 6

json finite_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json roots_json(const ComplexVector& p) {
  std::vector<std::pair<double, double>> v;
  for (Eigen::Index i = 0; i < p.size(); ++i) v.emplace_back(p[i].real(), p[i].imag());
  std::sort(v.begin(), v.end());
  json out = json::array();
  for (const auto& [re, im] : v) out.push_back({re, im});
  return out;
}

json tf_json(const TransferFunction& tf) {
  json j = {{"num", to_json(tf.num)}, {"den", to_json(tf.den)}};
  if (tf.dt > 0) j["dt"] = tf.dt;
  return j;
}

json margins_json(const ctl::Margins& m) {
  return {{"gain_margin", finite_or_null(m.gain_margin)},
          {"gain_margin_dB", finite_or_null(m.gain_margin_dB)},
          {"phase_margin_deg", finite_or_null(m.phase_margin_deg)},
          {"phase_crossover_rad_s", finite_or_null(m.phase_crossover_rad_s)},
          {"gain_crossover_rad_s", finite_or_null(m.gain_crossover_rad_s)}};
}

// Poles on or outside the stability boundary (a closed loop with none is stable).
int unstable_count(const ComplexVector& p, bool discrete) {
  int n = 0;
  for (Eigen::Index i = 0; i < p.size(); ++i) n += discrete ? std::abs(p[i]) >= 1.0 : p[i].real() >= 0.0;
  return n;
}

// Poles strictly outside it (an integrator on the boundary is not counted): the P of Nyquist's
// criterion for an open loop.
int outside_count(const ComplexVector& p) {
  int n = 0;
  for (Eigen::Index i = 0; i < p.size(); ++i) n += std::abs(p[i]) > 1.0 + 1e-9;
  return n;
}

// Continuous closed-loop poles: the roots of T's denominator (L's den + num).
ComplexVector closed_poles(const LinearLoop& l) {
  return l.closed_c ? ctl::roots(l.closed_c->den) : ComplexVector(l.closed_d.A.eigenvalues());
}

// A grid spanning the loop's poles and zeros, a decade beyond either side; the discrete
// curves stop below the Nyquist frequency.
Vector bode_grid(const LinearLoop& l, int points, double Ts) {
  double lo = INFINITY, hi = 0.0;
  if (l.loop_c) {
    for (const ComplexVector& r : {ctl::roots(l.loop_c->num), ctl::roots(l.loop_c->den)})
      for (Eigen::Index i = 0; i < r.size(); ++i)
        if (std::abs(r[i]) > 1e-9) {
          lo = std::min(lo, std::abs(r[i]));
          hi = std::max(hi, std::abs(r[i]));
        }
  }
  const double nyquist = M_PI / Ts;
  if (!std::isfinite(lo)) lo = hi = 1.0;
  lo = std::clamp(lo / 10.0, 1e-3, nyquist / 100.0);
  hi = std::clamp(hi * 10.0, lo * 100.0, 1e6);
  if (!l.loop_c) hi = nyquist;
  return ctl::logspace(std::log10(lo), std::log10(hi), points);
}

json bode_json(const LinearLoop& l, int points, double Ts) {
  const Vector w = bode_grid(l, points, Ts);
  const double nyquist = M_PI / Ts;
  Eigen::Index nd = 0;
  while (nd < w.size() && w(nd) < nyquist) ++nd;
  json out = {{"omega_rad_s", to_json(w)}, {"nyquist_rad_s", nyquist}};
  if (l.loop_c) {
    const ctl::FrequencyResponse f = ctl::freqresp(*l.loop_c, w);
    out["continuous"] = {{"magnitude_dB", to_json(f.magnitude_dB)}, {"phase_deg", to_json(f.phase_deg)}};
  }
  const ctl::FrequencyResponse f = ctl::freqresp(l.loop_d, w.head(nd));
  json mag = to_json(f.magnitude_dB), ph = to_json(f.phase_deg);
  for (Eigen::Index i = nd; i < w.size(); ++i) {
    mag.push_back(nullptr);
    ph.push_back(nullptr);
  }
  out["discrete"] = {{"magnitude_dB", mag}, {"phase_deg", ph}};
  return out;
}

json pole_zero_json(const LinearLoop& l) {
  json out = json::object();
  if (l.closed_c) {
    const ComplexVector p = closed_poles(l);
    out["continuous"] = {{"poles", roots_json(p)}, {"zeros", roots_json(ctl::roots(l.closed_c->num))},
                         {"stable", unstable_count(p, false) == 0}};
  }
  const StateSpace r_to_gap{l.closed_d.A, l.closed_d.B.col(0), l.closed_d.C.row(0), Matrix::Zero(1, 1), l.closed_d.dt};
  const ComplexVector p = l.closed_d.A.eigenvalues();
  out["discrete"] = {{"poles", roots_json(p)}, {"zeros", roots_json(ctl::zeros(r_to_gap))}, {"stable", unstable_count(p, true) == 0},
                     {"sample_time_s", l.closed_d.dt}};
  if (l.observer_poles.size() > 0) out["observer_poles"] = roots_json(l.observer_poles);
  return out;
}

// The discrete closed loop run on the experiment's reference from the loop's steady state at
// the first reference (from rest at the operating point when the loop is unstable).
json prediction_json(const LinearLoop& l, const Experiment& ex, const ctl::NominalModel& model) {
  const double Ts = ex.sample_time_s, g0 = l.operating_gap_m;
  const long long total = std::llround(ex.duration_s / Ts);
  const long long steps = std::min(total, kMaxPredictedSteps);
  const long long stride = std::max(1LL, (steps + static_cast<long long>(kPredictionPoints) - 1) / static_cast<long long>(kPredictionPoints));
  const Matrix& A = l.closed_d.A;
  const Matrix& B = l.closed_d.B;
  const Matrix& C = l.closed_d.C;
  const Matrix& D = l.closed_d.D;
  const auto n = A.rows();
  const bool stable = unstable_count(A.eigenvalues(), true) == 0;
  Vector in(3), x = Vector::Zero(n), xn(n), y(2);
  in << ex.reference->value(0.0) - g0, l.bias, 1.0;
  if (stable) x = (Matrix::Identity(n, n) - A).partialPivLu().solve(B * in);
  json t = json::array(), r = json::array(), gap = json::array(), u = json::array();
  const bool has_u = !l.input_unit.empty();
  const double umin = ex.controller->output_min(), umax = ex.controller->output_max();
  json travel = nullptr, saturates = nullptr, diverged = nullptr;
  for (long long k = 0; k < steps; ++k) {   // the trace's rows: t = 0 .. duration − Ts
    const double tk = static_cast<double>(k) * Ts;
    const double rk = ex.reference->value(tk);
    in(0) = rk - g0;
    y.noalias() = C * x;
    y.noalias() += D * in;
    const double gk = g0 + y(0), uk = l.u_eq + l.bias + y(1);
    if (travel.is_null() && (gk < model.gap_min_m() || gk > model.gap_max_m())) travel = tk;
    if (has_u && saturates.is_null() && (uk < umin || uk > umax)) saturates = tk;
    if (k % stride == 0 || k == steps - 1 || (!travel.is_null() && travel.get<double>() == tk)) {
      t.push_back(tk);
      r.push_back(rk);
      gap.push_back(gk);
      if (has_u) u.push_back(uk);
    }
    if (!std::isfinite(y(0)) || std::abs(y(0)) > 1.0) {
      diverged = tk;
      break;
    }
    if (!travel.is_null()) break;   // the ball is on a stop: the linear model ends there
    xn.noalias() = A * x;
    xn.noalias() += B * in;
    x.swap(xn);
  }
  json out = {{"t_s", t}, {"reference_m", r}, {"gap_m", gap}, {"stride", stride}, {"leaves_travel_at_s", travel},
              {"diverged_at_s", diverged}, {"starts", stable ? "settled at the first reference" : "at rest at the operating gap (the loop is unstable)"}};
  if (has_u) {
    out["u"] = u;
    out["u_unit"] = l.input_unit;
    out["saturates_at_s"] = saturates;
  }
  if (steps < total) out["truncated_at_s"] = static_cast<double>(steps) * Ts;
  return out;
}

// ---- root locus ---------------------------------------------------------------------------

struct LocusRequest {
  std::string parameter;
  std::string key;             // the parameters' key (Q for "Q[2]")
  std::optional<size_t> index;
  double nominal = 1.0;
  Vector values;
};

// The gains a locus can run over: every number among the controller's parameters, an entry
// of K or of Q's diagonal, and the loop gain.
std::vector<std::string> sweepable(const json& params) {
  std::vector<std::string> out{"loop_gain"};
  for (const auto& [k, v] : params.items()) {
    if (v.is_number()) out.push_back(k);
    if ((k == "K" || k == "Q") && v.is_array())
      for (size_t i = 0; i < v.size(); ++i) out.push_back(k + "[" + std::to_string(i) + "]");
  }
  return out;
}

double nominal_value(const json& params, const LocusRequest& q) {
  if (q.parameter == "loop_gain") return 1.0;
  const json& v = params.at(q.key);
  if (!q.index) return v.get<double>();
  const json& e = v.at(*q.index);
  return e.is_array() ? e.at(*q.index).get<double>() : e.get<double>();
}

std::string default_parameter(const std::string& law, const json& params) {
  if ((law == "pd" || law == "pid") && params.contains("Kp")) return "Kp";
  if (params.contains("k1")) return "k1";
  return "loop_gain";
}

LocusRequest parse_locus(const json* opt, const LinearLoop& loop, const json& params, Issues& issues) {
  LocusRequest q;
  const json empty = json::object();
  ObjectReader r(opt ? *opt : empty, "locus", issues);
  const std::vector<std::string> names = sweepable(params);
  q.parameter = r.choice("parameter", names, default_parameter(loop.law, params));
  const auto points = r.integer("points", 81, 3, 401);
  const bool has_from = r.has("from"), has_to = r.has("to");
  const double from = r.number("from", 0.0), to = r.number("to", 0.0);
  r.finish();
  if (q.parameter.empty() || !points) return q;
  const auto bracket = q.parameter.find('[');
  q.key = q.parameter.substr(0, bracket);
  if (bracket != std::string::npos) q.index = std::stoul(q.parameter.substr(bracket + 1));
  q.nominal = nominal_value(params, q);
  if (q.nominal == 0.0 && !r.has("parameter") && !has_from) {   // the default gain is 0 here: sweep the loop gain
    q = LocusRequest{};
    q.parameter = q.key = "loop_gain";
  }
  double lo = from, hi = to;
  if (has_from != has_to) issues.add(has_from ? "locus.to" : "locus.from", nullptr, "give both from and to, or neither");
  if (!has_from && !has_to) {
    if (q.nominal == 0.0) issues.add("locus.from", nullptr, q.parameter + " is 0 here: give from and to");
    lo = q.nominal / 10.0;
    hi = q.nominal * 10.0;
  }
  if (has_from && has_to && !(lo != hi)) issues.add("locus.to", opt ? &(*opt)["to"] : nullptr, "must differ from from");
  if (!std::isfinite(hi - lo) || std::abs(lo) > 1e12 || std::abs(hi) > 1e12)
    issues.add("locus.to", nullptr, "from and to must lie within ±1e12");
  if (!issues.empty()) return q;
  const bool logarithmic = lo * hi > 0.0;
  if (logarithmic) {
    const double sign = lo > 0 ? 1.0 : -1.0;
    q.values = sign * ctl::logspace(std::log10(std::abs(lo)), std::log10(std::abs(hi)), static_cast<int>(*points));
  } else {
    q.values = Vector::LinSpaced(*points, lo, hi);
  }
  return q;
}

// The closed-loop poles with the parameter at v: the loop gain scales L; any other parameter
// is designed again from the document.
ComplexVector poles_at(const LocusRequest& q, double v, const LinearLoop& nominal, const Experiment& ex, const json& controller) {
  if (q.parameter == "loop_gain") {
    if (nominal.loop_c) {
      const Vector num = v * nominal.loop_c->num;
      Vector den = nominal.loop_c->den;
      den.tail(num.size()) += num;
      return ctl::roots(den);
    }
    const StateSpace& L = nominal.loop_d;
    return Matrix(L.A - v * L.B * L.C).eigenvalues();
  }
  json c = controller;
  c.erase("from_paper");
  json& slot = q.index ? c["parameters"][q.key][*q.index] : c["parameters"][q.key];
  if (slot.is_array()) slot[*q.index] = v;
  else slot = v;
  json expanded;
  auto law = parse_controller(c, *ex.controller_model, ex.sample_time_s, &expanded);
  return closed_poles(linear_loop(*law, expanded, *ex.controller_model, ex.sample_time_s, ex.reference->value(0.0), nominal.operating_gap_m));
}

// Orders each step's poles along the branches of the previous one (nearest first).
std::vector<std::complex<double>> follow(const std::vector<std::optional<std::complex<double>>>& prev, const ComplexVector& p) {
  std::vector<std::complex<double>> out(static_cast<size_t>(p.size()));
  std::vector<bool> used(static_cast<size_t>(p.size()), false);
  for (size_t b = 0; b < out.size(); ++b) {
    size_t best = 0;
    double dist = INFINITY;
    for (size_t i = 0; i < out.size(); ++i) {
      if (used[i]) continue;
      const double d = b < prev.size() && prev[b] ? std::abs(p[static_cast<Eigen::Index>(i)] - *prev[b]) : static_cast<double>(i);
      if (d < dist) {
        dist = d;
        best = i;
      }
    }
    used[best] = true;
    out[b] = p[static_cast<Eigen::Index>(best)];
  }
  return out;
}

json locus_json(const LocusRequest& q, const LinearLoop& loop, const Experiment& ex, const json& controller) {
  std::vector<json> branches;
  std::vector<std::optional<std::complex<double>>> prev;
  json values = json::array();
  int skipped = 0;
  std::string why;
  for (Eigen::Index k = 0; k < q.values.size(); ++k) {
    const double v = q.values(k);
    values.push_back(v);
    std::vector<std::complex<double>> ordered;
    try {
      ordered = follow(prev, poles_at(q, v, loop, ex, controller));
    } catch (const std::exception& e) {
      ++skipped;
      if (why.empty()) why = std::string(e.what()).substr(0, 300);
    }
    if (branches.size() < ordered.size()) branches.resize(ordered.size(), json(std::vector<json>(static_cast<size_t>(k), nullptr)));
    prev.assign(branches.size(), std::nullopt);
    for (size_t b = 0; b < branches.size(); ++b) {
      if (b < ordered.size()) {
        branches[b].push_back({ordered[b].real(), ordered[b].imag()});
        prev[b] = ordered[b];
      } else {
        branches[b].push_back(nullptr);
      }
    }
  }
  json out = {{"parameter", q.parameter}, {"nominal", q.nominal}, {"values", values}, {"branches", branches},
              {"domain", loop.closed_c ? "continuous" : "discrete"}, {"nominal_poles", roots_json(closed_poles(loop))},
              {"skipped", skipped}};
  if (!why.empty()) out["first_skip_reason"] = why;
  if (q.parameter == "loop_gain" && loop.loop_c) {
    out["open_loop_poles"] = roots_json(ctl::roots(loop.loop_c->den));
    out["open_loop_zeros"] = roots_json(ctl::roots(loop.loop_c->num));
  }
  return out;
}

json views_json(const LinearLoop& loop, const LocusRequest& q, const Experiment& ex, const json& controller, int bode_points) {
  const int unstable_open = outside_count(loop.loop_d.A.eigenvalues());
  json loop_j = {{"broken_at", "the plant input"}, {"model", loop.model}, {"discrete", tf_json(exact_tf(loop.loop_d))},
                 {"open_loop_unstable_poles", unstable_open}};
  json margins = {{"discrete", margins_json(ctl::margin(loop.loop_d))}};
  if (loop.loop_c) {
    loop_j["continuous"] = tf_json(*loop.loop_c);
    margins["continuous"] = margins_json(ctl::margin(*loop.loop_c));
  } else {
    loop_j["continuous"] = nullptr;
    loop_j["no_continuous"] = loop.no_continuous;
  }
  return {{"law", loop.law},
          {"operating_gap_m", loop.operating_gap_m},
          {"u_eq", loop.input_unit.empty() ? json(nullptr) : json(loop.u_eq)},
          {"input_offset", loop.bias},
          {"sample_time_s", ex.sample_time_s},
          {"loop", loop_j},
          {"margins", margins},
          {"bode", bode_json(loop, bode_points, ex.sample_time_s)},
          {"pole_zero", pole_zero_json(loop)},
          {"prediction", prediction_json(loop, ex, *ex.controller_model)},
          {"locus", locus_json(q, loop, ex, controller)}};
}

}  // namespace

json design_views(const Experiment& ex, const json& options) {
  Issues issues;
  const json empty = json::object();
  ObjectReader top(options.is_null() ? empty : options, "", issues);
  const json* locus = top.get("locus");
  const auto bode_points = top.integer("bode_points", 400, 20, 2000);
  top.finish();
  const json& controller = ex.document.at("controller");
  if (const auto* lc = dynamic_cast<const ctl::LinearController*>(ex.controller.get());
      lc && lc->discrete_system().A.rows() > kMaxLoopStates) {
    issues.add("controller", nullptr, "the design views take controllers of at most " + std::to_string(kMaxLoopStates) +
                                          " states; this one has " + std::to_string(lc->discrete_system().A.rows()));
    issues.throw_if_any();
  }
  LinearLoop loop;
  try {
    loop = linear_loop(*ex.controller, controller, *ex.controller_model, ex.sample_time_s, ex.reference->value(0.0));
  } catch (const std::invalid_argument& e) {   // DesignError (no linear design), ParameterError (no equilibrium)
    issues.add("controller.type", &controller.at("type"), std::string(e.what()).substr(0, 300));
    issues.throw_if_any();
  }
  if (loop.closed_d.A.rows() > kMaxLoopStates) {   // the views cost O(n³) per frequency and per locus value
    issues.add("controller", nullptr, "the design views take loops of at most " + std::to_string(kMaxLoopStates) +
                                          " states; this one has " + std::to_string(loop.closed_d.A.rows()));
    issues.throw_if_any();
  }
  const LocusRequest q = parse_locus(locus, loop, controller.at("parameters"), issues);
  issues.throw_if_any();
  try {
    return views_json(loop, q, ex, controller, static_cast<int>(bode_points.value_or(400)));
  } catch (const std::invalid_argument& e) {   // DesignError, ParameterError of a degenerate loop
    issues.add("controller", nullptr, "the design views cannot be computed for this loop: " + std::string(e.what()).substr(0, 300));
    issues.throw_if_any();
  }
  return nullptr;
}

}  // namespace maglev::config
