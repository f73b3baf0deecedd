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
// classic 4-stage RK4 table, which is not first-same-as-last. The three plants are not stiff at
// a 1 ms sample (the fastest linearized poles are below 100 rad/s: |λh| < 0.1), so an explicit
// fixed-step method is both accurate (tests/sim/accuracy_test.cpp bounds the difference to a
// reference solution) and cheapest per sample; BENCHMARKS.md has the measurements behind the
// choice (adaptive ERK and CVODE BDF were slower for the same accuracy).
// The command changes at every sample, so the integrator is reset at every sample boundary:
// ARKODE may otherwise reuse f(t_k, x_k) evaluated with the previous command (for its
// interpolant), which would be wrong for a held input.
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

}  // namespace

struct SimulatedRig::Impl {
  const ctl::NominalModel* model = nullptr;
  NonIdealities ni;
  int n = 0, gi = 0, vi = 0, ci = -1;
  double lo = 0, hi = 0, mass = 0, Fs = 0, Fc = 0, u_min = 0, u_max = 0;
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
  std::unique_ptr<void, ArkodeDeleter> mem;
  std::unique_ptr<std::remove_pointer_t<ARKodeButcherTable>, TableDeleter> table;
  ctl::PlantEvents* events = nullptr;
  int root_info[3] = {0, 0, 0};

  double* x() { return N_VGetArrayPointer(y.get()); }

  // Net force along the gap other than dry friction, per unit mass, at state s.
  double other_accel(const double* s) {
    model->rhs(s, u, dx.data());
    return dx[static_cast<size_t>(vi)];
  }

  static int rhs(realtype, N_Vector yv, N_Vector ydot, void* user) {
    auto* self = static_cast<Impl*>(user);
    const double* s = N_VGetArrayPointer(yv);
    double* d = N_VGetArrayPointer(ydot);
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
    const double* s = N_VGetArrayPointer(yv);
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
  std::copy(m.x0.begin(), m.x0.end(), m.x());
  m.mem.reset(check_ptr(ERKStepCreate(&Impl::rhs, 0.0, m.y.get(), ctx), "ERKStepCreate"));
  check(ERKStepSetUserData(m.mem.get(), &m), "ERKStepSetUserData");
  // Classic RK4: c = (0, 1/2, 1/2, 1), b = (1/6, 1/3, 1/3, 1/6); not first-same-as-last.
  realtype c[4] = {0.0, 0.5, 0.5, 1.0};
  realtype A[16] = {0, 0, 0, 0, 0.5, 0, 0, 0, 0, 0.5, 0, 0, 0, 0, 1.0, 0};
  realtype b[4] = {1.0 / 6, 1.0 / 3, 1.0 / 3, 1.0 / 6};
  if (options.method == IntegratorOptions::Method::rk4_fixed) {
    m.table.reset(check_ptr(ARKodeButcherTable_Create(4, 4, 0, c, A, b, nullptr), "ARKodeButcherTable_Create"));
    check(ERKStepSetTable(m.mem.get(), m.table.get()), "ERKStepSetTable");
    check(ERKStepSetFixedStep(m.mem.get(), m.h), "ERKStepSetFixedStep");
  } else {   // for comparison (bench/): ARKODE's default adaptive ERK
    if (!(options.rtol > 0.0) || !(options.atol > 0.0)) throw ctl::ParameterError("rtol, atol: must be > 0");
    check(ERKStepSStolerances(m.mem.get(), options.rtol, options.atol), "ERKStepSStolerances");
  }
  check(ERKStepSetMaxNumSteps(m.mem.get(), 100000), "ERKStepSetMaxNumSteps");
  check(ERKStepSetInterpolantType(m.mem.get(), ARK_INTERP_HERMITE), "ERKStepSetInterpolantType");
  m.set_roots(true);
}

SimulatedRig::~SimulatedRig() = default;

std::span<const double> SimulatedRig::true_state() const {
  return {N_VGetArrayPointer(impl_->y.get()), static_cast<size_t>(impl_->n)};
}

long SimulatedRig::rhs_evaluations() const {
  long n = 0;
  check(ERKStepGetNumRhsEvals(impl_->mem.get(), &n), "ERKStepGetNumRhsEvals");
  return n;
}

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
  m.reset_at(m.t, changed);   // a new held command: no stage from the previous one is reused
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
