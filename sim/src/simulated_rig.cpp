// The simulated rig: the true plant of a preset integrated with SUNDIALS ARKODE.
//
// Problem: x' = f(x, u) of PLANTS.md (through control::NominalModel::rhs, the same equations
// the controllers' model uses, with the true parameters), u held constant over each sample
// (zero-order hold), plus dry friction and hard travel limits handled as a hybrid system with
// modes: free (moving), resting against the low or the high stop, stuck by static friction.
// Each mode has its own root functions (ARKODE rootfinding on the step's interpolant):
//   free:    gap − gap_min ↓, gap_max − gap ↓, and with friction dir·v ↓ (velocity reversal)
//   resting: the net force leaving the stop exceeds the static friction ↑
//   stuck:   ±(net other force) − F_s ↑
// A root stops the integration there; the state is mended (bounce with restitution, rest,
// stick, slip) and ARKODE is reset at that point.
//
// Method: ERKStep (explicit Runge–Kutta) with a fixed step of Ts/steps_per_sample and the
// classic 4-stage RK4 table, which is not first-same-as-last; no error control, so no tolerance
// applies (the adaptive ERK of IntegratorOptions, rtol/atol, is only a benchmark comparison).
// The three plants are not stiff at a 1 ms sample (the fastest linearized poles are below
// 100 rad/s: |λh| < 0.1), so an explicit fixed-step method is both accurate (the
// SimulatedRigAccuracy test in tests/sim/simulated_rig_test.cpp bounds the difference to a
// 64-steps-per-sample solution) and cheapest per sample; BENCHMARKS.md has the measurements
// behind the choice (adaptive ERK was slower for the same accuracy; implicit CVODE BDF would
// only add a linear solve to a non-stiff problem).
// The command changes at every sample, so the integrator is reset at every sample boundary:
// ARKODE may otherwise reuse f(t_k, x_k) evaluated with the previous command (for its
// interpolant), which would be wrong for a held input.
//
// Speed (measured in BENCHMARKS.md; ARKODE's per-step machinery dominates for 2–3 states):
//   - Two ERKStep integrators with the same settings, one with the root functions and one
//     without. Each sample is first integrated without them; if no root function changed sign
//     between the ends of any step (the only way ARKODE detects a root), that result is the
//     one rootfinding would have produced, bit for bit, and is kept. Otherwise (a contact,
//     reversal or slip may lie in the sample) the sample is integrated again from its start
//     with rootfinding. Whichever integrator runs a sample is reset at its start, as above.
//   - ARKODE's per-step vector operations on y (linear combination, linear sum, scale, const,
//     WRMS norm) are replaced by small-vector kernels doing the same arithmetic in the same
//     order as the serial N_Vector's (bit-identical), without its per-call overhead.
// Every SUNDIALS call is checked; every handle is owned by a unique_ptr with its deleter.
#include "maglev/sim/simulated_rig.h"

#include <arkode/arkode_erkstep.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <stdexcept>

namespace maglev::sim {

namespace ctl = maglev::control;

NonIdealities default_nonidealities(const std::string& preset) {
  NonIdealities n;
  if (preset == "ecp-730") {
    n.quantization_m = 80e-6;
    n.static_friction_ratio = 0.20;
    n.coulomb_friction_ratio = 0.10;
  }
  return n;
}

std::vector<config::ExtraParameter> nonideality_parameters(const std::string& preset) {
  std::vector<config::ExtraParameter> p{
      {"noise_std_m", 0.0, 0.01, "white Gaussian noise on the measured gap (m)"},
      {"quantization_m", 0.0, 0.01, "quantization step of the measured gap (m)"},
      {"current_noise_std_A", 0.0, 1.0, "white Gaussian noise on the measured coil current (A)"},
      {"restitution", 0.0, 0.95, "coefficient of restitution at the travel limits"},
      {"static_friction_ratio", 0.0, 2.0, "static dry friction F_s / (m g)"},
      {"coulomb_friction_ratio", 0.0, 2.0, "Coulomb dry friction F_c / (m g), at most the static one"},
      {"stick_velocity_m_s", 1e-9, 1e-2, "break-away velocity of a stuck body that starts to slide (m/s)"},
  };
  (void)preset;
  return p;
}

config::ParseOptions parse_options() {
  config::ParseOptions o;
  for (const auto& name : ctl::preset_names()) o.extra_plant_parameters[name] = nonideality_parameters(name);
  return o;
}

namespace {

enum class Mode { free, rest_low, rest_high, stuck };

struct ContextDeleter {
  void operator()(SUNContext c) const { SUNContext_Free(&c); }
};
struct VectorDeleter {
  void operator()(N_Vector v) const { N_VDestroy(v); }
};
struct ArkodeDeleter {
  void operator()(void* m) const { ERKStepFree(&m); }
};
struct TableDeleter {
  void operator()(ARKodeButcherTable t) const { ARKodeButcherTable_Free(t); }
};

void check(int flag, const char* call) {
  if (flag < 0) {
    std::ostringstream os;
    os << "SUNDIALS " << call << " failed with flag " << flag;
    throw std::runtime_error(os.str());
  }
}
template <typename T>
T check_ptr(T p, const char* call) {
  if (!p) throw std::runtime_error(std::string("SUNDIALS ") + call + " returned NULL");
  return p;
}

// Small-vector kernels for the N_Vector operations ARKODE's explicit stepping uses per step
// (the plants have 2 or 3 states). They do the same arithmetic in the same order as the serial
// N_Vector's own operations, so results are bit-identical; what they save is the generic
// loops' per-call overhead, which dominates at this size.
template <int N>
void lincomb_n(int nvec, const realtype* c, const N_Vector* X, N_Vector z) {
  realtype* zd = NV_DATA_S(z);
  if (X[0] == z) {   // z = c0 z + sum c_i X_i (c0 == 1: no scaling, as the serial version)
    if (c[0] != 1.0)
      for (int j = 0; j < N; ++j) zd[j] *= c[0];
  } else {
    const realtype* xd = NV_DATA_S(X[0]);
    for (int j = 0; j < N; ++j) zd[j] = c[0] * xd[j];
  }
  for (int i = 1; i < nvec; ++i) {   // vector by vector, as the serial version (z may alias X[i])
    const realtype* xd = NV_DATA_S(X[i]);
    const realtype ci = c[i];
    for (int j = 0; j < N; ++j) zd[j] += ci * xd[j];
  }
}
// N > 0: the length known at compile time (unrolled); 0: read from the vector.
template <int N>
void scale_n(realtype c, N_Vector x, N_Vector z) {
  const sunindextype n = N > 0 ? N : NV_LENGTH_S(x);
  const realtype* xd = NV_DATA_S(x);
  realtype* zd = NV_DATA_S(z);
  if (z == x) {
    for (sunindextype i = 0; i < n; ++i) zd[i] *= c;
  } else if (c == 1.0) {
    for (sunindextype i = 0; i < n; ++i) zd[i] = xd[i];
  } else if (c == -1.0) {
    for (sunindextype i = 0; i < n; ++i) zd[i] = -xd[i];
  } else {
    for (sunindextype i = 0; i < n; ++i) zd[i] = c * xd[i];
  }
}
void small_scale(realtype c, N_Vector x, N_Vector z) {
  switch (NV_LENGTH_S(x)) {
    case 2: scale_n<2>(c, x, z); return;
    case 3: scale_n<3>(c, x, z); return;
    default: scale_n<0>(c, x, z); return;
  }
}
// The serial version's special cases reduce to these three formulas (its others, such as
// y += a x or z = b y − x, give the same IEEE results as a x + b y).
template <int N>
void linear_sum_n(realtype a, N_Vector x, realtype b, N_Vector y, N_Vector z) {
  const sunindextype n = N > 0 ? N : NV_LENGTH_S(x);
  const realtype* xd = NV_DATA_S(x);
  const realtype* yd = NV_DATA_S(y);
  realtype* zd = NV_DATA_S(z);
  if (a == b) {
    for (sunindextype i = 0; i < n; ++i) zd[i] = a * (xd[i] + yd[i]);
  } else if (a == -b) {
    for (sunindextype i = 0; i < n; ++i) zd[i] = a * (xd[i] - yd[i]);
  } else {
    for (sunindextype i = 0; i < n; ++i) zd[i] = (a * xd[i]) + (b * yd[i]);
  }
}
void small_linear_sum(realtype a, N_Vector x, realtype b, N_Vector y, N_Vector z) {
  switch (NV_LENGTH_S(x)) {
    case 2: linear_sum_n<2>(a, x, b, y, z); return;
    case 3: linear_sum_n<3>(a, x, b, y, z); return;
    default: linear_sum_n<0>(a, x, b, y, z); return;
  }
}
void small_const(realtype c, N_Vector z) {
  const sunindextype n = NV_LENGTH_S(z);
  realtype* zd = NV_DATA_S(z);
  for (sunindextype i = 0; i < n; ++i) zd[i] = c;
}
// As the serial version: one vector is a scale, two a linear sum, more the fused loop.
int small_linear_combination(int nvec, realtype* c, N_Vector* X, N_Vector z) {
  if (nvec == 1) {
    small_scale(c[0], X[0], z);
    return 0;
  }
  if (nvec == 2) {
    small_linear_sum(c[0], X[0], c[1], X[1], z);
    return 0;
  }
  switch (NV_LENGTH_S(z)) {
    case 2: lincomb_n<2>(nvec, c, X, z); return 0;
    case 3: lincomb_n<3>(nvec, c, X, z); return 0;
    default: return N_VLinearCombination_Serial(nvec, c, X, z);
  }
}
realtype small_wrms_norm(N_Vector x, N_Vector w) {
  const sunindextype n = NV_LENGTH_S(x);
  const realtype* xd = NV_DATA_S(x);
  const realtype* wd = NV_DATA_S(w);
  realtype sum = 0.0;
  for (sunindextype i = 0; i < n; ++i) {
    const realtype p = xd[i] * wd[i];
    sum += p * p;
  }
  return std::sqrt(sum / static_cast<realtype>(n));
}

}  // namespace

struct SimulatedRig::Impl {
  const ctl::NominalModel* model = nullptr;
  NonIdealities ni;
  int n = 0, gi = 0, vi = 0, ci = -1;
  double lo = 0, hi = 0, mass = 0, weight = 0, Fs = 0, Fc = 0, u_min = 0, u_max = 0;
  double Ts = 0, h = 0;
  bool friction = false;
  bool needs_settle = true;
  Mode mode = Mode::free;
  double dir = 1.0;   // sliding direction while free with friction
  double u = 0.0;
  double t = 0.0;
  long k = 0;
  std::vector<double> x0, dx, scratch;
  std::mt19937_64 rng;
  std::uint64_t seed = 0;
  std::unique_ptr<std::remove_pointer_t<SUNContext>, ContextDeleter> ctx;
  std::unique_ptr<std::remove_pointer_t<N_Vector>, VectorDeleter> y;
  std::unique_ptr<void, ArkodeDeleter> mem;    // with the root functions
  std::unique_ptr<void, ArkodeDeleter> fast;   // the same integrator without them
  int fixed_steps = 0;
  bool root_free_first = true;
  long nfe_warmup = 0;                          // evaluations of the constructor's warm-up
  std::vector<double> x_start;                  // the state at the sample's start (fallback)
  double g_start[3] = {0, 0, 0}, g_now[3] = {0, 0, 0};
  std::unique_ptr<std::remove_pointer_t<ARKodeButcherTable>, TableDeleter> table;
  ctl::PlantEvents* events = nullptr;
  int root_info[3] = {0, 0, 0};

  double* x() { return NV_DATA_S(y.get()); }   // serial vectors: the data pointer directly

  // Net force along the gap other than dry friction, per unit mass, at state s.
  double other_accel(const double* s) {
    model->rhs(s, u, dx.data());
    return dx[static_cast<size_t>(vi)];
  }

  static int rhs(realtype, N_Vector yv, N_Vector ydot, void* user) {
    auto* self = static_cast<Impl*>(user);
    const double* s = NV_DATA_S(yv);
    double* d = NV_DATA_S(ydot);
    // A Runge–Kutta stage may probe a point beyond a stop before the root is located; the model
    // is not defined there (and the force laws divide by the gap), so the gap is held at the
    // stop for the evaluation.
    const double g = s[self->gi];
    if (g < self->lo || g > self->hi) {
      double* c = self->scratch.data();
      std::copy(s, s + self->n, c);
      c[self->gi] = std::clamp(g, self->lo, self->hi);
      s = c;
    }
    self->model->rhs(s, self->u, d);
    switch (self->mode) {
      case Mode::free:
        if (self->friction) d[self->vi] -= (self->Fc / self->mass) * self->dir;
        break;
      case Mode::rest_low:
      case Mode::rest_high:
      case Mode::stuck:
        d[self->gi] = 0.0;
        d[self->vi] = 0.0;
        break;
    }
    return 0;
  }

  static int roots(realtype, N_Vector yv, realtype* g, void* user) {
    auto* self = static_cast<Impl*>(user);
    const double* s = NV_DATA_S(yv);
    g[0] = g[1] = g[2] = 1.0;
    switch (self->mode) {
      case Mode::free:
        g[0] = s[self->gi] - self->lo;
        g[1] = self->hi - s[self->gi];
        if (self->friction) g[2] = self->dir * s[self->vi];
        break;
      case Mode::rest_low:
        g[0] = self->mass * self->other_accel(s) - self->Fs;
        break;
      case Mode::rest_high:
        g[0] = -self->mass * self->other_accel(s) - self->Fs;
        break;
      case Mode::stuck: {
        const double F = self->mass * self->other_accel(s);
        g[0] = F - self->Fs;
        g[1] = -F - self->Fs;
        break;
      }
    }
    return 0;
  }

  // Three root functions in every mode (unused ones are a constant 1, never crossing), so that
  // a change of mode only changes their meaning and directions: ARKODE's root arrays are sized
  // once and the real-time path allocates nothing.
  static constexpr int kRoots = 3;
  void set_roots(bool first) {
    int dirs[kRoots] = {0, 0, 0};
    switch (mode) {
      case Mode::free:
        dirs[0] = dirs[1] = dirs[2] = -1;
        break;
      case Mode::rest_low:
      case Mode::rest_high:
      case Mode::stuck:
        dirs[0] = dirs[1] = dirs[2] = 1;
        break;
    }
    if (first) {
      check(ERKStepRootInit(mem.get(), kRoots, &Impl::roots), "ERKStepRootInit");
      check(ERKStepSetNoInactiveRootWarn(mem.get()), "ERKStepSetNoInactiveRootWarn");
    }
    check(ERKStepSetRootDirection(mem.get(), dirs), "ERKStepSetRootDirection");
  }

  // Chooses the mode for the current state (at a start, or after a bounce or a reversal).
  void settle_mode() {
    double* s = x();
    const double a = other_accel(s);
    const double F = mass * a;
    const double g = s[gi];
    if (g <= lo && (s[vi] <= 0.0) && F - Fs <= 0.0) {
      s[gi] = lo;
      s[vi] = 0.0;
      mode = Mode::rest_low;
    } else if (g >= hi && (s[vi] >= 0.0) && -F - Fs <= 0.0) {
      s[gi] = hi;
      s[vi] = 0.0;
      mode = Mode::rest_high;
    } else if (friction && s[vi] == 0.0 && std::abs(F) <= Fs) {
      mode = Mode::stuck;
    } else {
      mode = Mode::free;
      if (friction) {
        if (s[vi] != 0.0) {
          dir = s[vi] > 0 ? 1.0 : -1.0;
        } else {   // breaking away: start at the stick band's edge in the direction of the force
          dir = F > 0 ? 1.0 : -1.0;
          s[vi] = dir * ni.stick_velocity_m_s;
        }
      }
    }
  }

  // Restarts the integrator at (tr, y); the root functions change only with the mode.
  void reset_at(double tr, bool mode_may_have_changed) {
    check(ERKStepReset(mem.get(), tr, y.get()), "ERKStepReset");
    if (mode_may_have_changed) set_roots(false);
  }

  // A new held command can put a resting or stuck body's net force beyond the static friction
  // at once (no root: the root functions are already past zero at the sample's start). Frees it.
  // Returns true when the mode changed.
  bool depart_if_forced() {
    if (mode == Mode::free) return false;
    const double F = mass * other_accel(x());
    const bool leave = (mode == Mode::rest_low && F - Fs > 0.0) || (mode == Mode::rest_high && -F - Fs > 0.0) ||
                       (mode == Mode::stuck && std::abs(F) - Fs > 0.0);
    if (!leave) return false;
    double* s = x();
    if (mode == Mode::stuck) ++events->slip_events;
    mode = Mode::free;
    dir = F > 0 ? 1.0 : -1.0;
    s[vi] = friction ? dir * ni.stick_velocity_m_s : 0.0;
    return true;
  }

  // The margin below which a root function counts as possibly zero: its scale in this mode.
  double root_margin(int i) const {
    if (mode != Mode::free) return kRootMargin * weight;      // forces (N)
    return kRootMargin * (i < 2 ? hi - lo : (hi - lo) / Ts);  // gaps (m), velocity (m/s)
  }

  // True when every root function keeps, in g_now, the strict sign it had at the sample's
  // start and stays clear of zero by the margin.
  bool same_signs() {
    roots(0.0, y.get(), g_now, this);
    for (int i = 0; i < kRoots; ++i)
      if (!(g_now[i] * g_start[i] > 0.0 && std::abs(g_now[i]) > root_margin(i))) return false;
    return true;
  }

  // Integrates the sample [t, t_end] with the root-free integrator `fast` and returns true when
  // no root function changed sign (or came within the margin of zero) at any step end. The
  // integrator with the root functions would then have found no root either (ARKODE detects a
  // root only as a sign change between the two ends of a step, or an exact zero at one), and,
  // taking the same steps with the same arithmetic, would have returned the same state: the
  // result is bit-identical to integrating with rootfinding (checked on every example's full
  // trace, at 1 and 4 steps per sample). Otherwise restores the state of the sample's start and
  // returns false; the caller integrates the sample again with rootfinding.
  bool evolve_without_roots(double t_end) {
    double* s = x();
    std::copy(s, s + n, x_start.begin());
    roots(t, y.get(), g_start, this);
    for (int i = 0; i < kRoots; ++i)
      if (!(std::abs(g_start[i]) > root_margin(i))) return false;
    check(ERKStepReset(fast.get(), t, y.get()), "ERKStepReset");
    bool ok = true;
    double tret = t;
    if (fixed_steps > 0) {
      // One step at a time (ARK_ONE_STEP), as many as the rooted integrator takes. It runs with
      // a stop time at t_end; that matters only for the last step, and only when t + h misses
      // t_end in floating point: ARKODE then shortens the step by a few ulps or interpolates to
      // t_end. The stop time is set in exactly those samples (the same arithmetic); otherwise
      // the step lands on t_end and the stop time would only cost an interpolation at the
      // step's end.
      for (int j = 0; ok && j < fixed_steps; ++j) {
        if (j == fixed_steps - 1 && tret + h != t_end)
          check(ERKStepSetStopTime(fast.get(), t_end), "ERKStepSetStopTime");
        check(ERKStepEvolve(fast.get(), t_end, y.get(), &tret, ARK_ONE_STEP), "ERKStepEvolve");
        ok = same_signs();
      }
    } else {   // adaptive (bench/ only): every step with the stop time
      check(ERKStepSetStopTime(fast.get(), t_end), "ERKStepSetStopTime");
      while (ok && tret < t_end - 1e-12 * Ts) {
        check(ERKStepEvolve(fast.get(), t_end, y.get(), &tret, ARK_ONE_STEP), "ERKStepEvolve");
        ok = same_signs();
      }
    }
    if (!ok) std::copy(x_start.begin(), x_start.end(), s);
    return ok;
  }

  long total_rhs_evaluations() const {
    long a = 0, b = 0;
    check(ERKStepGetNumRhsEvals(mem.get(), &a), "ERKStepGetNumRhsEvals");
    check(ERKStepGetNumRhsEvals(fast.get(), &b), "ERKStepGetNumRhsEvals");
    return a + b;
  }

  // Handles a root found at time tr in the current mode.
  void on_root(double tr) {
    check(ERKStepGetRootInfo(mem.get(), root_info), "ERKStepGetRootInfo");
    double* s = x();
    const Mode before = mode;
    if (mode == Mode::free && (root_info[0] != 0 || root_info[1] != 0)) {
      const bool low = root_info[0] != 0;
      ++events->contact_events;
      s[gi] = low ? lo : hi;
      const double rebound = -ni.restitution * s[vi];
      // A slow rebound ends in rest against the stop (no endless chatter of tiny bounces).
      s[vi] = std::abs(rebound) < kRestVelocity ? 0.0 : rebound;
      if (s[vi] == 0.0) {
        mode = low ? Mode::rest_low : Mode::rest_high;
        // Unless the force already pulls it away.
        settle_mode();
      } else {
        mode = Mode::free;
        if (friction) dir = s[vi] > 0 ? 1.0 : -1.0;
      }
    } else if (mode == Mode::free && friction && root_info[2] != 0) {
      s[vi] = 0.0;   // velocity reversal: stick, or slide on the other way
      settle_mode();
    } else if (mode != Mode::free) {
      s[vi] = 0.0;
      mode = Mode::free;
      const double F = mass * other_accel(s);
      if (friction) {
        dir = F > 0 ? 1.0 : -1.0;
        s[vi] = dir * ni.stick_velocity_m_s;
        if (before == Mode::stuck) ++events->slip_events;
      }
    }
    reset_at(tr, true);
  }

  // The measurement of the current state: noise, then quantization (as a sensor and its ADC).
  ctl::Measurement measure() {
    const double* s = x();
    ctl::Measurement out;
    double g = s[gi];
    if (ni.noise_std_m > 0) g += ni.noise_std_m * normal(rng);
    if (ni.quantization_m > 0) g = ni.quantization_m * std::round(g / ni.quantization_m);
    out.gap_m = g;
    if (ci >= 0) {
      double i = s[ci];
      if (ni.current_noise_std_A > 0) i += ni.current_noise_std_A * normal(rng);
      out.current_A = i;
    }
    return out;
  }

  std::normal_distribution<double> normal{0.0, 1.0};
  // A root function this close to zero (relative to its scale) at a step end is treated as a
  // possible root: far above the round-off by which the two integrators' end points may differ.
  static constexpr double kRootMargin = 1e-9;
  static constexpr double kRestVelocity = 5e-3;   // m/s: a rebound slower than this rests
};

SimulatedRig::SimulatedRig(std::unique_ptr<ctl::NominalModel> true_model, const NonIdealities& ni,
                           const ctl::Vector& x0, double sample_time_s, std::uint64_t seed,
                           const IntegratorOptions& options)
    : impl_(std::make_unique<Impl>()), model_(std::move(true_model)), Ts_(sample_time_s) {
  if (!model_) throw ctl::ParameterError("model: a simulated rig needs a model");
  Impl& m = *impl_;
  m.model = model_.get();
  m.ni = ni;
  m.n = model_->states();
  m.gi = model_->gap_index();
  m.vi = model_->velocity_index();
  m.ci = model_->current_index();
  m.lo = model_->gap_min_m();
  m.hi = model_->gap_max_m();
  m.mass = model_->get("mass_kg");
  const double weight = m.mass * model_->get("gravity_m_s2");
  m.weight = weight;
  m.Fs = ni.static_friction_ratio * weight;
  m.Fc = ni.coulomb_friction_ratio * weight;
  m.friction = m.Fs > 0.0 || m.Fc > 0.0;
  m.u_min = model_->input_min();
  m.u_max = model_->input_max();
  m.Ts = sample_time_s;
  m.seed = seed;
  m.events = &events_;
  if (!std::isfinite(sample_time_s) || sample_time_s <= 0.0)
    throw ctl::ParameterError("sample_time_s: must be a finite number > 0");
  if (options.steps_per_sample < 1) throw ctl::ParameterError("steps_per_sample: must be >= 1");
  if (ni.coulomb_friction_ratio > ni.static_friction_ratio)
    throw ctl::ParameterError("coulomb_friction_ratio: must not exceed static_friction_ratio");
  if (!(ni.restitution >= 0.0 && ni.restitution < 1.0))
    throw ctl::ParameterError("restitution: must be in [0, 1)");
  if (x0.size() != m.n) throw ctl::ParameterError("initial_state: wrong number of states");
  const double g0 = x0(m.gi);
  if (!x0.allFinite() || g0 < m.lo || g0 > m.hi)
    throw ctl::ParameterError("initial_state.gap_m: must be within the travel");
  if (!(options.max_step_s > 0.0)) throw ctl::ParameterError("max_step_s: must be > 0");
  const int steps = std::max(options.steps_per_sample,
                             static_cast<int>(std::ceil(sample_time_s / options.max_step_s - 1e-9)));
  m.h = sample_time_s / steps;
  m.x0.assign(x0.data(), x0.data() + x0.size());
  m.dx.assign(static_cast<size_t>(m.n), 0.0);
  m.scratch.assign(static_cast<size_t>(m.n), 0.0);

  SUNContext ctx = nullptr;
  check(SUNContext_Create(nullptr, &ctx), "SUNContext_Create");
  m.ctx.reset(ctx);
  m.y.reset(check_ptr(N_VNew_Serial(m.n, ctx), "N_VNew_Serial"));
  // Fused vector operations: one loop for a Runge–Kutta stage combination instead of a chain of
  // pairwise sums (ARKODE's clones of y inherit them). Measured in BENCHMARKS.md.
  check(N_VEnableFusedOps_Serial(m.y.get(), SUNTRUE), "N_VEnableFusedOps_Serial");
  // The small-vector kernels (above) for the operations ARKODE calls per step; ARKODE's copies
  // of y (N_VClone) inherit them. Measured in BENCHMARKS.md.
  if (options.small_vector_kernels) {
    m.y->ops->nvlinearcombination = &small_linear_combination;
    m.y->ops->nvlinearsum = &small_linear_sum;
    m.y->ops->nvscale = &small_scale;
    m.y->ops->nvconst = &small_const;
    m.y->ops->nvwrmsnorm = &small_wrms_norm;
  }
  std::copy(m.x0.begin(), m.x0.end(), m.x());
  // Classic RK4: c = (0, 1/2, 1/2, 1), b = (1/6, 1/3, 1/3, 1/6); not first-same-as-last.
  realtype c[4] = {0.0, 0.5, 0.5, 1.0};
  realtype A[16] = {0, 0, 0, 0, 0.5, 0, 0, 0, 0, 0.5, 0, 0, 0, 0, 1.0, 0};
  realtype b[4] = {1.0 / 6, 1.0 / 3, 1.0 / 3, 1.0 / 6};
  if (options.method == IntegratorOptions::Method::rk4_fixed)
    m.table.reset(check_ptr(ARKodeButcherTable_Create(4, 4, 0, c, A, b, nullptr), "ARKodeButcherTable_Create"));
  else if (!(options.rtol > 0.0) || !(options.atol > 0.0))
    throw ctl::ParameterError("rtol, atol: must be > 0");
  // Two integrators with the same method and settings: `mem` with the root functions, `fast`
  // without (see evolve_without_roots).
  auto make = [&] {
    void* p = check_ptr(ERKStepCreate(&Impl::rhs, 0.0, m.y.get(), ctx), "ERKStepCreate");
    std::unique_ptr<void, ArkodeDeleter> owned(p);
    check(ERKStepSetUserData(p, &m), "ERKStepSetUserData");
    if (options.method == IntegratorOptions::Method::rk4_fixed) {
      check(ERKStepSetTable(p, m.table.get()), "ERKStepSetTable");
      check(ERKStepSetFixedStep(p, m.h), "ERKStepSetFixedStep");
    } else {   // for comparison (bench/): ARKODE's default adaptive ERK
      check(ERKStepSStolerances(p, options.rtol, options.atol), "ERKStepSStolerances");
    }
    check(ERKStepSetMaxNumSteps(p, 100000), "ERKStepSetMaxNumSteps");
    check(ERKStepSetInterpolantType(p, ARK_INTERP_HERMITE), "ERKStepSetInterpolantType");
    return owned;
  };
  if (options.method == IntegratorOptions::Method::rk4_fixed) m.fixed_steps = steps;
  m.root_free_first = options.root_free_first;
  m.mem = make();
  m.fast = make();
  m.set_roots(true);
  m.x_start.assign(static_cast<size_t>(m.n), 0.0);
  // Warm-up: each integrator's first step allocates its work vectors; one step of each here
  // keeps apply() free of allocation even when the rooted integrator is first needed late.
  // The state is restored and start() resets both; rhs_evaluations() leaves these out.
  m.u = std::clamp(0.0, m.u_min, m.u_max);
  for (void* p : {m.mem.get(), m.fast.get()}) {
    double tret = 0.0;
    check(ERKStepSetStopTime(p, m.h), "ERKStepSetStopTime");
    check(ERKStepEvolve(p, m.h, m.y.get(), &tret, ARK_ONE_STEP), "ERKStepEvolve");
    std::copy(m.x0.begin(), m.x0.end(), m.x());
    check(ERKStepReset(p, 0.0, m.y.get()), "ERKStepReset");
  }
  m.nfe_warmup = m.total_rhs_evaluations();
}

SimulatedRig::~SimulatedRig() = default;

std::span<const double> SimulatedRig::true_state() const {
  return {N_VGetArrayPointer(impl_->y.get()), static_cast<size_t>(impl_->n)};
}

long SimulatedRig::rhs_evaluations() const { return impl_->total_rhs_evaluations() - impl_->nfe_warmup; }

ctl::Measurement SimulatedRig::start() {
  Impl& m = *impl_;
  events_ = {};
  m.rng.seed(m.seed);
  m.normal.reset();
  m.t = 0.0;
  m.k = 0;
  m.u = std::clamp(0.0, m.u_min, m.u_max);
  std::copy(m.x0.begin(), m.x0.end(), m.x());
  m.mode = Mode::free;
  m.needs_settle = true;   // the mode at t = 0 depends on the first command (see apply)
  m.reset_at(0.0, true);
  return m.measure();
}

ctl::Measurement SimulatedRig::apply(double command) {
  Impl& m = *impl_;
  m.u = std::isfinite(command) ? std::clamp(command, m.u_min, m.u_max) : m.u;
  ++m.k;
  const double t_end = static_cast<double>(m.k) * m.Ts;
  bool changed = true;
  if (m.needs_settle) {
    m.settle_mode();
    m.needs_settle = false;
  } else {
    changed = m.depart_if_forced();
  }
  if (changed) m.set_roots(false);
  if (!m.root_free_first || !m.evolve_without_roots(t_end)) {
    // A root may lie in this sample: integrate it again with the root functions.
    m.reset_at(m.t, false);   // a new held command: no stage from the previous one is reused
    check(ERKStepSetStopTime(m.mem.get(), t_end), "ERKStepSetStopTime");
    double tret = m.t;
    while (tret < t_end - 1e-12 * m.Ts) {
      const int flag = ERKStepEvolve(m.mem.get(), t_end, m.y.get(), &tret, ARK_NORMAL);
      check(flag, "ERKStepEvolve");
      if (flag == ARK_ROOT_RETURN) {
        m.on_root(tret);
        check(ERKStepSetStopTime(m.mem.get(), t_end), "ERKStepSetStopTime");
      }
    }
  }
  m.t = t_end;
  if (!std::all_of(m.x(), m.x() + m.n, [](double v) { return std::isfinite(v); })) {
    std::ostringstream os;
    os << "the simulation of " << m.model->preset() << " diverged at t = " << t_end << " s";
    throw std::runtime_error(os.str());
  }
  // The gap never leaves the travel (roots are located to round-off; clamp that round-off).
  double* s = m.x();
  s[m.gi] = std::clamp(s[m.gi], m.lo, m.hi);
  return m.measure();
}

std::unique_ptr<SimulatedRig> make_simulated_rig(const config::Experiment& ex, const IntegratorOptions& options) {
  NonIdealities ni = default_nonidealities(ex.plant.preset);
  const auto& p = ex.plant.parameters;
  auto take = [&](const char* name, double& field) {
    if (p.contains(name)) field = p[name].get<double>();
  };
  take("noise_std_m", ni.noise_std_m);
  take("quantization_m", ni.quantization_m);
  take("current_noise_std_A", ni.current_noise_std_A);
  take("restitution", ni.restitution);
  take("static_friction_ratio", ni.static_friction_ratio);
  take("coulomb_friction_ratio", ni.coulomb_friction_ratio);
  take("stick_velocity_m_s", ni.stick_velocity_m_s);
  return std::make_unique<SimulatedRig>(ex.plant.model->clone(), ni, ex.plant.initial_state, ex.sample_time_s,
                                        ex.plant.seed, options);
}

}  // namespace maglev::sim
