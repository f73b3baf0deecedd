// The identification experiments (see identification.h and docs/identification.md).
//
// Every point is an ordinary experiment built as a document and parsed by
// config::parse_experiment (so the plant block is validated and built exactly as `simulate`
// does), run on the simulated rig through control::Loop. A thin Plant wrapper records the
// measured coil current (the Loop's trace keeps the true states; a student reads an ammeter).
// The analysis reads the trace's measured gap and command and the recorded current, and the
// controller's model (m, g, R, and for c1-step a, b); never the true plant's parameters.
#include "maglev/sim/identification.h"

#include "maglev/config/issues.h"
#include "maglev/control/loop.h"
#include "maglev/control/state_feedback.h"
#include "maglev/sim/simulated_rig.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <sstream>
#include <stdexcept>

namespace maglev::sim {

namespace ctl = maglev::control;
using config::ConfigError;
using config::ConfigIssue;
using config::json;
using namespace config;

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// How close to a stop a point may be: at a stop the body rests against it and the balance of
// forces no longer holds (the gap reads the stop whatever the current).
constexpr double kStopMarginCauca_m = 2.5e-4;
constexpr double kStopMarginEcp_m = 1e-3;
// A point is held when its mean measured gap is this close to the target and the body did not
// touch a stop while averaging.
constexpr double kHeldToleranceCauca_m = 2.5e-4;
constexpr double kHeldToleranceEcp_m = 5e-4;
// ... and its command was not saturated for half of the window or more (a stuck magnet whose
// integrator ran to the limit: the command says nothing about the static map).
constexpr double kMaxSaturation = 0.5;
// "Ball absent" for the amplifier map: the true plant's force constant is set to the smallest
// the preset accepts, so the magnet neither pulls the ball (it stays on the floor) nor adds the
// ball's share 2c/y to the inductance: the coil alone, L ≈ L1.
constexpr double kBallAbsentForceConstant = 1e-7;
// The equilibrium sweep's holding law (tuned for 50 µm of sensor noise at 2.5 … 7.5 mm, and
// noise-free at 1.5 mm): LQR weights on (y, v, i), R = 1; the velocity filter's time constant is
// kHoldTauTimesPole / p with p = sqrt(2 g / y), the ball's unstable pole at the gap (slower
// filtering, less noise, where the ball is slower).
const json kHoldQ = {1e3, 1.0, 1.0};
constexpr double kHoldTauTimesPole = 0.45;
constexpr double kHoldKi = 5.0;
constexpr double kHoldMaxOffset = 0.5;
// The longest identification run accepted (simulated time over every point), s.
constexpr double kMaxTotal_s = 3600.0;

json num_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json vec_json(const std::vector<double>& v) {
  json a = json::array();
  for (double x : v) a.push_back(num_or_null(x));
  return a;
}

std::string preset_for(const std::string& type) {
  if (type == "equilibrium-sweep" || type == "amplifier-map") return "cauca-lowcost";
  return "ecp-730";
}

std::vector<double> linspace(double a, double b, int n) {
  std::vector<double> v;
  for (int k = 0; k < n; ++k) v.push_back(a + (b - a) * k / (n - 1));
  return v;
}

// An array of numbers, each in `range` (described by `each`), with at least min_count entries
// (and at most 200).
std::vector<double> read_list(ObjectReader& r, const std::string& key, const std::vector<double>& fallback,
                              Range range, const std::string& each, size_t min_count, Issues& issues) {
  const json* v = r.get(key);
  if (!v) return fallback;
  const std::string path = r.child(key);
  const std::string accepted = "must be an array of " + std::to_string(min_count) + " to 200 numbers, each " +
                               range.text() + " (" + each + ")";
  if (!v->is_array() || v->size() < min_count || v->size() > 200) {
    issues.add(path, v, accepted);
    return {};
  }
  std::vector<double> out;
  bool good = true;
  for (size_t i = 0; i < v->size(); ++i) {
    const json& e = (*v)[i];
    const double d = e.is_number() ? e.get<double>() : kNaN;
    if (!std::isfinite(d) || !range.contains(d)) {
      issues.add(index_path(path, i), &e, "must be " + range.text() + " (" + each + ")");
      good = false;
    }
    out.push_back(d);
  }
  return good ? out : std::vector<double>{};
}

bool has_two_distinct(const std::vector<double>& v) {
  for (double x : v)
    if (std::abs(x - v.front()) > 0.0) return true;
  return false;
}

// ---- running one point ---------------------------------------------------------------------

// Forwards to the simulated rig and records the measured coil current of every sample.
class RecordingPlant final : public ctl::Plant {
 public:
  RecordingPlant(ctl::Plant& plant, size_t samples) : plant_(plant) { current_.reserve(samples + 1); }
  std::span<const std::string> state_names() const override { return plant_.state_names(); }
  int gap_index() const override { return plant_.gap_index(); }
  double sample_time_s() const override { return plant_.sample_time_s(); }
  ctl::Measurement start() override {
    current_.clear();
    const ctl::Measurement m = plant_.start();
    current_.push_back(m.current_A);
    return m;
  }
  ctl::Measurement apply(double command) override {
    const ctl::Measurement m = plant_.apply(command);
    current_.push_back(m.current_A);
    return m;
  }
  std::span<const double> true_state() const override { return plant_.true_state(); }
  ctl::PlantEvents events() const override { return plant_.events(); }
  // Entry k: the measurement the controller saw at sample k (row k of the trace).
  const std::vector<double>& measured_current() const { return current_; }

 private:
  ctl::Plant& plant_;
  std::vector<double> current_;
};

// The integral action of the equilibrium sweep's holding law: u = u_sf + x_I,
// x_I' = kI·(r − y), around the core's state feedback u_sf designed at the gap. kI is set from
// the model's closed-loop DC gain G from an input offset to the gap, kI = ki/G, so that the
// integral's pole is near −ki; with the model's error the state feedback alone would hold the
// ball off the target, the integral brings the mean measured gap to it. x_I is clamped to
// ±max_offset and frozen while the output saturates in the direction it pushes (anti-windup).
class CommandIntegralController final : public ctl::Controller {
 public:
  CommandIntegralController(std::unique_ptr<ctl::Controller> inner, double kI, double max_offset)
      : Controller(inner->sample_time_s(), inner->output_min(), inner->output_max()),
        inner_(std::move(inner)), kI_(kI), max_(max_offset) {
    std::vector<std::string> names(inner_->estimate_names().begin(), inner_->estimate_names().end());
    names.push_back("command_integral");
    set_estimate_names(std::move(names));
  }
  std::string_view type() const override { return "state-feedback+integral"; }
  void reset() override {
    inner_->reset();
    xI_ = 0.0;
  }
  ctl::Command step(const ctl::Measurement& m, double reference_m) override {
    const ctl::Command ci = inner_->step(m, reference_m);
    if (ci.status == ctl::StepStatus::invalid_measurement) return ci;
    const ctl::Command c = finish(ci.unsaturated + xI_);
    const auto e = inner_->estimates();
    std::copy(e.begin(), e.end(), estimates_.begin());
    estimates_.back() = xI_;
    const double d = sample_time_s() * kI_ * (reference_m - m.gap_m);
    const bool deepens = (c.unsaturated > output_max() && d > 0) || (c.unsaturated < output_min() && d < 0);
    if (std::isfinite(d) && !deepens) xI_ = std::clamp(xI_ + d, -max_, max_);
    return c;
  }

 private:
  std::unique_ptr<ctl::Controller> inner_;
  double kI_, max_;
  double xI_ = 0.0;
};

// The DC gain from an input offset to the gap of the model linearized at `gap` under u = −K·x
// (K in gap-first order): G = −C·(A − B·K)⁻¹·B.
double closed_loop_dc_gain(const ctl::NominalModel& model, double gap, const ctl::Matrix& K_gap_first) {
  const ctl::Linearization lin = model.linearize_at_gap(gap);
  const std::vector<int> order = ctl::gap_first_order(model);
  ctl::Matrix K = ctl::Matrix::Zero(1, model.states());
  for (size_t k = 0; k < order.size(); ++k)
    K(0, order[k]) = K_gap_first(0, static_cast<Eigen::Index>(k));
  const ctl::Matrix Acl = lin.sys.A - lin.sys.B * K;
  return -(lin.sys.C * Acl.partialPivLu().solve(lin.sys.B))(0, 0);
}

// What the experiments share: the plant block, the sample time, the controller's model.
struct Setup {
  std::string type;
  json plant;                     // the document's plant block, without initial_state
  double Ts = 1e-3;
  json model = json::object();    // identification.model → controller.model
};

struct Window {
  double start_s = 0.0, end_s = 0.0;   // averaging window [start, end)
};

struct RunOutput {
  ctl::Trace trace;
  std::vector<double> current;          // measured coil current per sample (NaN if not measured)
  std::vector<ctl::PlantEvents> events_at;   // events at the start of each window
  ctl::PlantEvents events_end{};
};

// Builds the experiment of one run. The document was validated, so a refusal here is one only
// the point can show (e.g. no LQR design at that gap): it is reported under `path`.
config::Experiment build(const Setup& s, const json& initial_state, const json& controller,
                         const json& reference, double duration_s, const std::string& path, const json& value) {
  json plant = s.plant;
  plant["initial_state"] = initial_state;
  json c = controller;
  if (!s.model.empty()) c["model"] = s.model;
  const json doc = {{"plant", plant}, {"controller", c}, {"reference", reference},
                    {"sample_time_s", s.Ts}, {"duration_s", duration_s}};
  config::ParseOptions opt = parse_options();
  opt.max_duration_s = kMaxTotal_s;
  try {
    return config::parse_experiment(doc, opt);
  } catch (const ConfigError& e) {
    throw ConfigError(std::vector<ConfigIssue>{ConfigIssue{
        path, value.is_null() ? std::string() : value.dump(),
        std::string("the experiment of this point cannot be built: ") + e.what()}});
  }
}

// Runs an experiment; the noise stream of point k is its own (the plant, varied from the seed,
// is the same at every point).
RunOutput run(config::Experiment& ex, std::uint64_t point, const std::vector<Window>& windows,
              std::function<void(ctl::NominalModel&)> true_plant_edit = {}) {
  ex.plant.seed = ex.plant.seed ^ (point * 0x9E3779B97F4A7C15ULL);
  if (true_plant_edit) true_plant_edit(*ex.plant.model);
  auto rig = make_simulated_rig(ex);
  const size_t samples = static_cast<size_t>(std::lround(ex.duration_s / ex.sample_time_s));
  RecordingPlant plant(*rig, samples);
  ctl::Loop loop(plant, *ex.controller, *ex.reference, ex.duration_s);
  RunOutput out;
  out.events_at.assign(windows.size(), ctl::PlantEvents{});
  loop.start();
  for (;;) {
    for (size_t w = 0; w < windows.size(); ++w)
      if (loop.samples_done() == std::lround(windows[w].start_s / ex.sample_time_s)) out.events_at[w] = plant.events();
    if (!loop.step()) break;
  }
  out.events_end = plant.events();
  out.trace = loop.trace();
  out.current = plant.measured_current();
  out.current.resize(out.trace.rows());
  return out;
}

struct Averages {
  double gap_m = kNaN, gap_std_m = kNaN, current_A = kNaN, command = kNaN, saturation = kNaN;
  long samples = 0;
};

Averages average(const RunOutput& r, const Window& w) {
  const auto t = r.trace.column("t_s");
  const auto y = r.trace.column("measured_gap_m");
  const auto u = r.trace.column("command");
  const auto sat = r.trace.column("saturated");
  double sy = 0, syy = 0, si = 0, su = 0, ss = 0;
  long n = 0, ni = 0;
  const double eps = 1e-9;
  for (size_t k = 0; k < t.size(); ++k) {
    if (t[k] < w.start_s - eps || t[k] >= w.end_s - eps) continue;
    ++n;
    sy += y[k];
    syy += y[k] * y[k];
    su += u[k];
    ss += sat[k];
    if (std::isfinite(r.current[k])) {
      si += r.current[k];
      ++ni;
    }
  }
  Averages a;
  a.samples = n;
  if (n == 0) return a;
  const double dn = static_cast<double>(n);
  a.gap_m = sy / dn;
  a.gap_std_m = std::sqrt(std::max(0.0, syy / dn - a.gap_m * a.gap_m));
  a.command = su / dn;
  a.saturation = ss / dn;
  if (ni > 0) a.current_A = si / static_cast<double>(ni);
  return a;
}

// ---- the document -----------------------------------------------------------------------------

struct Parsed {
  Setup setup;
  json expanded;                                    // the expanded document
  std::unique_ptr<ctl::NominalModel> model;         // the controller's model (nominal + model)
  // type fields
  std::vector<double> points;                       // gaps, heights or inputs
  double settle_s = 0, average_s = 0;
  double current_threshold_A = 0;
  std::string holding = "fl-pi";
  double kp = 0, from_m = 0, to_m = 0, duration_s = 0;
  int smoothing = 1;
};

// Runs parse_experiment on the plant block with a trivial controller, to validate the plant
// (paths are the same: "plant...") and the identification's model overrides (reported under
// identification.model), and to obtain the true plant's travel and the controller's model.
std::optional<config::Experiment> probe(const json& plant, double Ts, const json* model, Issues& issues) {
  json c = {{"type", "open-loop"}, {"parameters", {{"profile", {{"type", "constant"}, {"value", 0.0}}}}}};
  if (model) c["model"] = *model;
  json doc = {{"plant", plant}, {"controller", c}, {"reference", {{"type", "constant"}}}, {"duration_s", 1.0}};
  if (std::isfinite(Ts)) doc["sample_time_s"] = Ts;
  try {
    return config::parse_experiment(doc, parse_options());
  } catch (const ConfigError& e) {
    bool passed = false;
    for (ConfigIssue i : e.issues()) {
      if (i.path.rfind("controller.model", 0) == 0) i.path = "identification.model" + i.path.substr(16);
      if (i.path.rfind("controller", 0) == 0 || i.path.rfind("reference", 0) == 0 || i.path == "duration_s")
        continue;   // the probe's own parts (refused only because the plant was)
      issues.list().push_back(i);
      passed = true;
    }
    if (!passed) throw std::logic_error(std::string("identification: the plant probe was refused: ") + e.what());
    return std::nullopt;
  }
}

// The plant block of an identification document, probed as an experiment's.
std::optional<config::Experiment> read_id_plant(const json* plant, const json* model, const std::string& want, Parsed& P,
                                                json& out, Issues& issues) {
  if (!plant) {
    issues.add("plant", nullptr, "is required: {\"preset\": \"" + (want.empty() ? std::string("...") : want) + "\", ...}");
    return std::nullopt;
  }
  if (!plant->is_object()) {
    issues.add("plant", plant, "must be a JSON object");
    return std::nullopt;
  }
  json p = *plant;
  if (p.contains("initial_state")) {
    issues.add("plant.initial_state", &p["initial_state"],
               "is not accepted in an identification document: each point of the experiment sets its own starting state");
    p.erase("initial_state");
  }
  const json* preset = plant->contains("preset") ? &(*plant)["preset"] : nullptr;
  if (!want.empty() && preset && preset->is_string()) {
    const auto names = ctl::preset_names();
    const bool known = std::find(names.begin(), names.end(), preset->get<std::string>()) != names.end();
    if (known && preset->get<std::string>() != want)
      issues.add("plant.preset", preset, "the " + P.setup.type + " identification runs on preset " + want + " only");
  }
  P.setup.plant = p;
  if (model && !model->is_object()) issues.add("identification.model", model, "must be a JSON object of parameter names to numbers");
  auto ex = probe(p, P.setup.Ts, (model && model->is_object()) ? model : nullptr, issues);
  if (ex) {
    json pe = ex->document["plant"];
    pe.erase("initial_state");
    out["plant"] = pe;
    if (ex->plant.preset == want || want.empty()) P.model = ex->controller_model->clone();
  }
  return ex;
}

// What the fields of one identification type are read with.
struct IdFields {
  ObjectReader& id;
  Parsed& P;
  json& iout;
  Issues& issues;
  Range gaps;              // where a point may be: within the travel, off the stops
  std::string gap_what;
  double settle_default = 2.0, average_default = 1.0;
};

void read_equilibrium_sweep(IdFields& F) {
  F.P.points = read_list(F.id, "gaps_m", {0.0015, 0.0025, 0.0035, 0.0045, 0.0055, 0.0065, 0.0075}, F.gaps, F.gap_what, 2,
                         F.issues);
  if (F.P.points.size() >= 2 && !has_two_distinct(F.P.points))
    F.issues.add(F.id.child("gaps_m"), F.id.get("gaps_m"), "must hold at least two different gaps (a line is fitted)");
  F.iout["gaps_m"] = F.P.points;
}

void read_amplifier_map(IdFields& F) {
  F.P.points = read_list(F.id, "inputs", linspace(0.1, 1.0, 10), between(0.0, 1.0), "a normalized duty", 2, F.issues);
  F.iout["inputs"] = F.P.points;
  F.settle_default = 0.5;
  F.average_default = 0.1;
  F.P.current_threshold_A = F.id.number("current_threshold_A", 0.005, positive());
  F.iout["current_threshold_A"] = num_or_null(F.P.current_threshold_A);
}

void read_static_sweep(IdFields& F) {
  Parsed& P = F.P;
  P.points = read_list(F.id, "heights_m", linspace(0.0033, 0.0382, 10), F.gaps, F.gap_what, 2, F.issues);
  if (P.points.size() >= 2 && !has_two_distinct(P.points))
    F.issues.add(F.id.child("heights_m"), F.id.get("heights_m"), "must hold at least two different heights (a line is fitted)");
  F.iout["heights_m"] = P.points;
  P.holding = F.id.choice("controller", {"fl-pi", "fl-switched"}, std::string("fl-pi"));
  F.iout["controller"] = P.holding;
  F.settle_default = 5.0;
  F.average_default = 5.0;
  // Heights the controller's model cannot hold within the input limit.
  if (P.model && !P.holding.empty())
    for (size_t k = 0; k < P.points.size(); ++k) {
      ctl::Vector x(P.model->states());
      double u = 0.0;
      const json hv = P.points[k];
      if (P.model->equilibrium_at(P.points[k], x.data(), u) && u > P.model->input_max())
        F.issues.add(index_path(F.id.child("heights_m"), k), &hv,
                     "the model needs u = " + num_text(u) + " V to hold this height, beyond the input limit " +
                         num_text(P.model->input_max()) + " V");
    }
}

void read_c1_step(IdFields& F) {
  Parsed& P = F.P;
  P.kp = F.id.number("kp", 1124.0, {0.0, 1e5, true, false});
  P.from_m = F.id.number("from_m", 0.01, F.gaps);
  P.to_m = F.id.number("to_m", 0.02, F.gaps);
  if (!std::isnan(P.from_m) && !std::isnan(P.to_m) && P.from_m == P.to_m)
    F.issues.add(F.id.child("to_m"), F.id.get("to_m"), "must differ from from_m (a step is needed)");
  const auto sm = F.id.integer("smoothing_samples", 5, 1, 101);
  if (sm && *sm % 2 == 0)
    F.issues.add(F.id.child("smoothing_samples"), F.id.get("smoothing_samples"), "must be odd (a centred moving average)");
  P.smoothing = sm ? static_cast<int>(*sm) : 1;
  F.iout["kp"] = num_or_null(P.kp);
  F.iout["from_m"] = num_or_null(P.from_m);
  F.iout["to_m"] = num_or_null(P.to_m);
  F.iout["smoothing_samples"] = P.smoothing;
  F.settle_default = 1.0;
}

// settle_s and duration_s (c1-step), or settle_s and average_s for each point.
void read_id_timing(IdFields& F) {
  Parsed& P = F.P;
  if (P.setup.type == "c1-step") {
    P.settle_s = F.id.number("settle_s", F.settle_default, {0.2, 600.0, false, false});
    P.duration_s = F.id.number("duration_s", 3.0, {1.0, 600.0, false, false});
    F.iout["settle_s"] = num_or_null(P.settle_s);
    F.iout["duration_s"] = num_or_null(P.duration_s);
    return;
  }
  P.settle_s = F.id.number("settle_s", F.settle_default, {0.0, 600.0, false, false});
  P.average_s = F.id.number("average_s", F.average_default, {0.0, 600.0, true, false});
  F.iout["settle_s"] = num_or_null(P.settle_s);
  F.iout["average_s"] = num_or_null(P.average_s);
  if (std::isfinite(P.average_s) && std::isfinite(P.setup.Ts) && P.average_s < P.setup.Ts)
    F.issues.add(F.id.child("average_s"), F.id.get("average_s"), "must be at least one sample time (" + num_text(P.setup.Ts) + " s)");
  const double total = static_cast<double>(P.points.size()) * (P.settle_s + P.average_s);
  if (std::isfinite(total) && total > kMaxTotal_s)
    F.issues.add("identification", nullptr,
                 "the points take " + num_text(total) + " s of simulated time; at most " + num_text(kMaxTotal_s) +
                     " s: fewer points or shorter settle_s/average_s");
}

// The fields of the identification's type, checked against the true rig's travel (plant.parameters
// may move the stops; the preset's when the plant block is refused).
void read_id_fields(ObjectReader& id, const std::string& want, const std::optional<config::Experiment>& ex, Parsed& P,
                    json& iout, Issues& issues) {
  const auto fallback = ctl::make_nominal_model(want);
  const ctl::NominalModel& travel = (ex && ex->plant.preset == want) ? *ex->plant.model : *fallback;
  const double lo = travel.gap_min_m(), hi = travel.gap_max_m();
  const double margin = want == "cauca-lowcost" ? kStopMarginCauca_m : kStopMarginEcp_m;
  IdFields F{id, P, iout, issues, between(lo + margin, hi - margin),
             "within the travel [" + num_text(lo) + ", " + num_text(hi) + "] m, at least " + num_text(margin * 1e3) +
                 " mm from either stop"};
  const std::string& t = P.setup.type;
  if (t == "equilibrium-sweep") read_equilibrium_sweep(F);
  else if (t == "amplifier-map") read_amplifier_map(F);
  else if (t == "static-sweep") read_static_sweep(F);
  else read_c1_step(F);
  read_id_timing(F);
}

Parsed parse(const json& doc) {
  Issues issues;
  ObjectReader top(doc, "", issues);
  if (!top.ok()) issues.throw_if_any();
  Parsed P;
  json out = json::object();
  P.setup.Ts = top.number("sample_time_s", 1e-3, between(config::kMinSampleTime_s, config::kMaxSampleTime_s));
  out["sample_time_s"] = num_or_null(P.setup.Ts);
  for (const char* key : {"name", "description"})
    if (const json* v = top.get(key)) {
      if (!v->is_string()) issues.add(key, v, "must be a string");
      else out[key] = *v;
    }
  // The type first: it decides the preset.
  const json* idj = top.get("identification");
  std::optional<ObjectReader> id;
  if (!idj) {
    issues.add("identification", nullptr, "is required: {\"type\": one of " + join(identification_types()) + ", ...}");
  } else {
    id.emplace(*idj, "identification", issues);
    if (id->ok()) P.setup.type = id->choice("type", identification_types(), std::nullopt);
  }
  const std::string want = P.setup.type.empty() ? "" : preset_for(P.setup.type);
  const json* model = (id && id->ok()) ? id->get("model") : nullptr;
  const auto ex = read_id_plant(top.get("plant"), model, want, P, out, issues);
  if (model && model->is_object()) P.setup.model = *model;
  json iout = {{"type", P.setup.type}};
  if (id && id->ok() && !P.setup.type.empty()) {
    read_id_fields(*id, want, ex, P, iout, issues);
    if (model && model->is_object()) iout["model"] = *model;
    id->finish();
  }
  top.finish();
  issues.throw_if_any();
  out["identification"] = iout;
  P.expanded = out;
  return P;
}

// ---- the four experiments -----------------------------------------------------------------------

json residual_json(const std::vector<double>& r) {
  double s = 0;
  for (double x : r) s += x * x;
  return {{"values", vec_json(r)}, {"rms", r.empty() ? json(nullptr) : json(std::sqrt(s / static_cast<double>(r.size())))}};
}

json point_json(const Averages& a, long contacts) {
  return {{"gap_m", num_or_null(a.gap_m)}, {"gap_std_m", num_or_null(a.gap_std_m)},
          {"coil_current_A", num_or_null(a.current_A)}, {"command", num_or_null(a.command)},
          {"saturation_fraction", num_or_null(a.saturation)}, {"contact_events", contacts}};
}

json equilibrium_sweep(const Parsed& P, json& warnings) {
  const ctl::NominalModel& model = *P.model;
  const double m = model.get("mass_kg"), g = model.get("gravity_m_s2");
  json points = json::array();
  std::vector<double> y, i, u;
  const double T = P.settle_s + P.average_s;
  const Window w{P.settle_s, T};
  json holding;
  for (size_t k = 0; k < P.points.size(); ++k) {
    const double gap = P.points[k];
    // Starts at the gap with the current the controller's model says holds it there.
    ctl::Vector x(model.states());
    double ueq = 0.0;
    model.equilibrium_at(gap, x.data(), ueq);
    const json init = {{"gap_m", gap}, {"velocity_m_per_s", 0.0}, {"coil_current_A", x(model.current_index())}};
    // The holding law (see CommandIntegralController): the core's state feedback on the
    // measured gap and coil current, velocity from the gap through s/(τs + 1), K = lqr on the
    // controller's model linearized at this gap, with an integral on the reference.
    const double tau = kHoldTauTimesPole / std::sqrt(2.0 * g / gap);
    const json controller = {{"type", "state-feedback"},
                             {"parameters", {{"operating_gap_m", gap},
                                             {"Q", kHoldQ},
                                             {"R", 1.0},
                                             {"velocity_filter_tau_s", tau}}}};
    if (holding.is_null()) {
      holding = controller;
      holding["parameters"]["operating_gap_m"] = "each gap";
      holding["parameters"]["velocity_filter_tau_s"] = "0.45/sqrt(2 g/gap): 3.9 ms at 1.5 mm ... 8.8 ms at 7.5 mm";
      holding["integral"] = {{"law", "u = u_state_feedback + x_I, x_I' = (ki/G)*(r - y), G the model's closed-loop DC gain at the gap"},
                             {"ki_per_s", kHoldKi}, {"max_offset", kHoldMaxOffset}};
    }
    auto ex = build(P.setup, init, controller, {{"type", "constant"}, {"value_m", gap}}, T,
                    index_path("identification.gaps_m", k), gap);
    const auto* sf = dynamic_cast<const ctl::StateFeedbackController*>(ex.controller.get());
    if (!sf) throw std::logic_error("identification: the holding law is not a state feedback");
    const double G = closed_loop_dc_gain(model, gap, sf->design().K);
    ex.controller = std::make_unique<CommandIntegralController>(std::move(ex.controller), kHoldKi / G,
                                                                kHoldMaxOffset);
    const RunOutput r = run(ex, k, {w});
    const Averages a = average(r, w);
    const long contacts = r.events_end.contact_events - r.events_at[0].contact_events;
    const bool held = contacts == 0 && std::abs(a.gap_m - gap) <= kHeldToleranceCauca_m && a.saturation < kMaxSaturation;
    json pj = point_json(a, contacts);
    pj["target_gap_m"] = gap;
    pj["held"] = held;
    points.push_back(pj);
    if (!held) {
      warnings.push_back("gap " + num_text(gap) + " m: the ball was not held there (mean gap " + num_text(a.gap_m) +
                         " m, " + std::to_string(contacts) + " contacts while averaging, command saturated " +
                         num_text(100.0 * a.saturation) + " % of the window); left out of the fits");
      continue;
    }
    y.push_back(a.gap_m);
    i.push_back(a.current_A);
    u.push_back(a.command);
  }
  json fit = json::object();
  if (y.size() >= 2 && has_two_distinct(y)) {
    // m g y² = c i²: least squares in c.
    double syi = 0, si4 = 0;
    for (size_t k = 0; k < y.size(); ++k) {
      syi += y[k] * y[k] * i[k] * i[k];
      si4 += i[k] * i[k] * i[k] * i[k];
    }
    const double c = m * g * syi / si4;
    std::vector<double> rf;
    for (size_t k = 0; k < y.size(); ++k) rf.push_back(m * g - c * i[k] * i[k] / (y[k] * y[k]));
    fit["force_constant"] = {{"relation", "m*g*y^2 = c*i^2 (least squares in c: c = m g sum(y^2 i^2) / sum(i^4))"},
                             {"c_N_m2_A2", c},
                             {"model_c_N_m2_A2", model.get("force_constant_N_m2_A2")},
                             {"residuals_N", residual_json(rf)},
                             {"residual_meaning", "m*g - c*i^2/y^2 at each point: the weight the fitted force law leaves unbalanced"}};
    std::vector<double> ycm;
    for (double v : y) ycm.push_back(v * 100.0);
    const LineFit L = fit_line(ycm, u);
    std::vector<double> ru;
    for (size_t k = 0; k < y.size(); ++k) ru.push_back(u[k] - (L.slope * ycm[k] + L.intercept));
    fit["equilibrium_line"] = {{"relation", "u_eq = slope_per_cm * y_cm + intercept (eq. 18)"},
                               {"slope_per_cm", L.slope},
                               {"slope_per_m", L.slope * 100.0},
                               {"intercept", L.intercept},
                               {"residuals", residual_json(ru)}};
  } else {
    warnings.push_back("fewer than two different gaps were held: nothing fitted");
  }
  fit["used_gaps_m"] = vec_json(y);   // the held points' mean gaps, in the order of the residuals
  fit["model_used"] = {{"mass_kg", m}, {"gravity_m_s2", g}};
  return {{"holding_controller", holding}, {"points", points}, {"fit", fit}};
}

json amplifier_map(const Parsed& P, json& warnings) {
  const ctl::NominalModel& model = *P.model;
  const double R = model.get("resistance_Ohm");
  const double T = P.settle_s + P.average_s;
  // One run: a staircase of the duty, each level held T.
  json steps = json::array();
  std::vector<Window> windows;
  for (size_t k = 0; k < P.points.size(); ++k) {
    if (k > 0) steps.push_back({{"time_s", static_cast<double>(k) * T}, {"value", P.points[k]}});
    windows.push_back({static_cast<double>(k) * T + P.settle_s, static_cast<double>(k + 1) * T});
  }
  const json controller = {{"type", "open-loop"},
                           {"parameters", {{"profile", {{"type", "steps"}, {"initial", P.points[0]}, {"steps", steps}}}}}};
  auto ex = build(P.setup, json::object(), controller, {{"type", "constant"}},
                  T * static_cast<double>(P.points.size()), "identification.inputs", P.points);
  const RunOutput r = run(ex, 0, windows, [](ctl::NominalModel& plant) {
    plant.set("force_constant_N_m2_A2", kBallAbsentForceConstant);
  });
  json points = json::array();
  std::vector<double> us, Gs;
  for (size_t k = 0; k < P.points.size(); ++k) {
    const Averages a = average(r, windows[k]);
    const double G = R * a.current_A;
    const bool used = a.current_A > P.current_threshold_A;
    points.push_back({{"input", P.points[k]}, {"coil_current_A", num_or_null(a.current_A)},
                      {"G_V", num_or_null(G)}, {"used_in_fit", used}});
    if (used) {
      us.push_back(P.points[k]);
      Gs.push_back(G);
    }
  }
  json fit = json::object();
  if (us.size() >= 2 && has_two_distinct(us)) {
    const LineFit L = fit_line(us, Gs);
    std::vector<double> res;
    for (size_t k = 0; k < us.size(); ++k) res.push_back(Gs[k] - (L.slope * us[k] + L.intercept));
    fit["amplifier"] = {{"relation", "G(u) = R*i = gain*max(0, u - dead_zone); a least-squares line on the points above current_threshold_A"},
                        {"gain_V", L.slope},
                        {"dead_zone", -L.intercept / L.slope},
                        {"model_gain_V", model.get("amplifier_gain_V")},
                        {"model_dead_zone", model.get("amplifier_dead_zone")},
                        {"residuals_V", residual_json(res)}};
  } else {
    warnings.push_back("fewer than two inputs gave a current above current_threshold_A: nothing fitted");
  }
  fit["used_inputs"] = vec_json(us);   // in the order of the residuals
  fit["model_used"] = {{"resistance_Ohm", R}};
  if (r.events_end.contact_events > 0)
    warnings.push_back("the (absent) ball moved: " + std::to_string(r.events_end.contact_events) + " contact events");
  return {{"conditions", {{"ball", "absent: the true plant's force_constant_N_m2_A2 is set to " +
                                       num_text(kBallAbsentForceConstant) +
                                       " (no pull on the ball, which rests on the floor, and no ball term in L(y))"}}},
          {"points", points},
          {"fit", fit}};
}

json static_sweep(const Parsed& P, json& warnings) {
  const ctl::NominalModel& model = *P.model;
  const double m = model.get("mass_kg"), g = model.get("gravity_m_s2");
  const double T = P.settle_s + P.average_s;
  const Window w{P.settle_s, T};
  const json controller = {{"type", P.holding}, {"from_paper", "paper"}};
  json points = json::array();
  std::vector<double> y, q, u;
  for (size_t k = 0; k < P.points.size(); ++k) {
    const double h = P.points[k];
    auto ex = build(P.setup, {{"gap_m", h}, {"velocity_m_per_s", 0.0}}, controller,
                    {{"type", "constant"}, {"value_m", h}}, T, index_path("identification.heights_m", k), h);
    const RunOutput r = run(ex, k, {w});
    const Averages a = average(r, w);
    const long contacts = r.events_end.contact_events - r.events_at[0].contact_events;
    const long slips = r.events_end.slip_events - r.events_at[0].slip_events;
    const bool held = contacts == 0 && std::abs(a.gap_m - h) <= kHeldToleranceEcp_m && a.command > 0.0 &&
                      a.saturation < kMaxSaturation;
    json pj = point_json(a, contacts);
    pj.erase("coil_current_A");
    pj["slip_events"] = slips;
    pj["target_height_m"] = h;
    pj["held"] = held;
    points.push_back(pj);
    if (a.saturation > 0.0)
      warnings.push_back("height " + num_text(h) + " m: the command saturated while averaging");
    if (!held) {
      warnings.push_back("height " + num_text(h) + " m: the magnet was not held there (mean " + num_text(a.gap_m) +
                         " m, command saturated " + num_text(100.0 * a.saturation) + " % of the window); left out of the fit");
      continue;
    }
    y.push_back(a.gap_m);
    u.push_back(a.command);
    q.push_back(std::pow(a.command, 0.25));
  }
  json fit = json::object();
  if (y.size() >= 2 && has_two_distinct(y)) {
    // u^(1/4) = (m g b)^(1/4)·(y + a): a line in y.
    const LineFit L = fit_line(y, q);
    const double b = std::pow(L.slope, 4) / (m * g);
    const double a = L.intercept / L.slope;
    std::vector<double> res;
    for (size_t k = 0; k < y.size(); ++k) res.push_back(u[k] - m * g * b * std::pow(y[k] + a, 4));
    fit["force_law"] = {{"relation", "u = m*g*b*(y + a)^4 (eq. 5), fitted as the line u^(1/4) = (m g b)^(1/4)*(y + a)"},
                        {"a_m", a},
                        {"b_V_N_m4", b},
                        {"a_cm", a * 100.0},
                        {"b_V_per_kg_cm_s2_cm4", b * 1e-10},
                        {"model_a_m", model.get("a_m")},
                        {"model_b_V_N_m4", model.get("b_V_N_m4")},
                        {"line", {{"slope_V14_per_m", L.slope}, {"intercept_V14", L.intercept},
                                  {"rms_residual_V14", L.rms_residual}}},
                        {"residuals_V", residual_json(res)}};
  } else {
    warnings.push_back("fewer than two different heights were held: nothing fitted");
  }
  fit["used_heights_m"] = vec_json(y);   // the held points' mean heights, in the order of the residuals
  fit["model_used"] = {{"mass_kg", m}, {"gravity_m_s2", g}};
  return {{"holding_controller", controller}, {"points", points}, {"fit", fit}};
}

std::vector<double> smooth(std::span<const double> v, int width) {
  const long n = static_cast<long>(v.size()), h = width / 2;
  std::vector<double> out(v.size());
  for (long k = 0; k < n; ++k) {
    const long a = std::max(0L, k - h), b = std::min(n - 1, k + h);
    double s = 0;
    for (long j = a; j <= b; ++j) s += v[static_cast<size_t>(j)];
    out[static_cast<size_t>(k)] = s / static_cast<double>(b - a + 1);
  }
  return out;
}

json c1_step(const Parsed& P, json& warnings) {
  const ctl::NominalModel& model = *P.model;
  const double m = model.get("mass_kg"), g = model.get("gravity_m_s2");
  const double a = model.get("a_m"), b = model.get("b_V_N_m4");
  const double T = P.settle_s + P.duration_s;
  json steps = json::array();
  steps.push_back({{"time_s", P.settle_s}, {"value_m", P.to_m}});
  const json reference = {{"type", "steps"}, {"initial_m", P.from_m}, {"steps", steps}};
  // The experiment parser requires a controller entry; eq. 6's cancelling law is not a document
  // type, so the document names an open loop and the built controller is swapped for the law.
  const json parser_controller = {{"type", "open-loop"}, {"parameters", {{"profile", {{"type", "constant"}, {"value", 0.0}}}}}};
  auto ex = build(P.setup, {{"gap_m", P.from_m}, {"velocity_m_per_s", 0.0}}, parser_controller, reference, T,
                  "identification", nullptr);
  ex.controller = std::make_unique<CancellingLawController>(m, g, a, b, P.kp, P.setup.Ts, model.input_min(),
                                                            model.input_max());
  const long k_step = std::lround(P.settle_s / P.setup.Ts);
  const RunOutput r = run(ex, 0, {Window{P.settle_s, T}});
  const auto y = r.trace.column("measured_gap_m");
  const auto sat = r.trace.column("saturated");
  const size_t ks = static_cast<size_t>(k_step);
  const long n_after = static_cast<long>(y.size()) - k_step;
  // Initial value: the mean over the last 0.2 s before the step; final: the last 0.5 s.
  const long n_init = std::lround(0.2 / P.setup.Ts), n_final = std::lround(0.5 / P.setup.Ts);
  double y0 = 0, yf = 0;
  for (long k = k_step - n_init; k < k_step; ++k) y0 += y[static_cast<size_t>(k)];
  y0 /= static_cast<double>(n_init);
  for (long k = static_cast<long>(y.size()) - n_final; k < static_cast<long>(y.size()); ++k) yf += y[static_cast<size_t>(k)];
  yf /= static_cast<double>(n_final);
  const double dir = P.to_m > P.from_m ? 1.0 : -1.0;
  const std::vector<double> ys = smooth(y.subspan(ks), P.smoothing);
  size_t kp_idx = 0;
  for (size_t k = 0; k < ys.size(); ++k)
    if (dir * ys[k] > dir * ys[kp_idx]) kp_idx = k;
  const double peak = ys[kp_idx];
  const double os = (peak - yf) / (yf - y0);
  double sat_after = 0;
  for (size_t k = ks; k < sat.size(); ++k) sat_after += sat[k];
  if (sat_after > 0)
    warnings.push_back("the command saturated on " + num_text(sat_after) +
                       " samples after the step: the law did not cancel the nonlinearity there; use a smaller step");
  json fit = {{"initial_m", y0}, {"final_m", yf}, {"peak_m", peak},
              {"peak_time_s", static_cast<double>(kp_idx) * P.setup.Ts},
              {"overshoot", os}, {"kp", P.kp}};
  if (os > 0.0 && os < 1.0) {
    const double zeta = damping_from_overshoot(os);
    const double wn = std::sqrt(P.kp);
    fit["damping_ratio"] = zeta;
    fit["c1_continuous_formula_per_s"] = 2.0 * zeta * wn;
    StepModel M;
    M.kp = P.kp;
    M.sample_time_s = P.setup.Ts;
    M.samples = n_after;
    M.smoothing = P.smoothing;
    M.gravity_m_s2 = g;
    M.from_m = P.from_m;
    M.to_m = P.to_m;
    const double c1_linear = c1_from_sampled_overshoot(os, M);
    M.a_m = a;
    const double c1 = c1_from_sampled_overshoot(os, M);
    fit["c1_per_s"] = num_or_null(c1);
    fit["c1_linear_sampled_per_s"] = num_or_null(c1_linear);
    if (!std::isfinite(c1)) warnings.push_back("no c1 in [0, 4 sqrt(kp)] gives this overshoot on the sampled model");
    fit["model_c1_per_s"] = model.get("c1_per_s");
    // The period tells whether the cancellation worked: ω_d = π / t_peak vs sqrt(kp)·sqrt(1 − ζ²).
    if (kp_idx > 0)
      fit["omega_n_from_peak_time_rad_s"] = kPi / (static_cast<double>(kp_idx) * P.setup.Ts) / std::sqrt(1.0 - zeta * zeta);
    fit["omega_n_expected_rad_s"] = wn;
  } else {
    fit["c1_per_s"] = nullptr;
    warnings.push_back("the response has no overshoot below 100 %: c1 cannot be read from it");
  }
  fit["method"] =
      "OS = (peak - final)/(final - initial) of the measured gap (centred moving average of smoothing_samples); "
      "c1_continuous_formula_per_s = 2*zeta*sqrt(kp), zeta = -ln(OS)/sqrt(pi^2 + ln^2(OS)) (the paper's reading); "
      "c1_linear_sampled_per_s = the c1 whose sampled linear response y'' = -c1*y' + kp*(r - y_k), the input held "
      "over each sample, has the same overshoot (corrects the half-sample delay of the hold: about -kp*Ts/2 on the "
      "apparent damping); c1_per_s = the same with the held force varying as ((y_k + a)/(y + a))^4 within the sample "
      "(a from the model; about +2*g*Ts/(y + a) of apparent damping): the plant of eq. 3 under the law, sampled";
  fit["model_used"] = {{"mass_kg", m}, {"gravity_m_s2", g}, {"a_m", a}, {"b_V_N_m4", b}};
  // The response, decimated to 1 point per 5 ms, for plotting.
  json resp = json::array();
  const auto t = r.trace.column("t_s");
  const long stride = std::max(1L, std::lround(0.005 / P.setup.Ts));
  for (size_t k = 0; k < y.size(); k += static_cast<size_t>(stride)) resp.push_back({t[k], y[k]});
  return {{"controller", {{"type", "cancelling-law"}, {"law", "u = m*b*(x1 + a)^4*(kp*(r - x1) + g), x1 the measured gap (eq. 6)"}}},
          {"points", {{"columns", {"t_s", "measured_gap_m"}}, {"rows", resp}}},
          {"events", {{"contact_events", r.events_end.contact_events}, {"slip_events", r.events_end.slip_events}}},
          {"fit", fit}};
}

}  // namespace

const std::vector<std::string>& identification_types() {
  static const std::vector<std::string> t{"equilibrium-sweep", "static-sweep", "c1-step", "amplifier-map"};
  return t;
}

LineFit fit_line(const std::vector<double>& x, const std::vector<double>& y) {
  const size_t n = x.size();
  if (n < 2 || y.size() != n) throw ctl::ParameterError("fit_line: needs two or more (x, y) points");
  double mx = 0, my = 0;
  for (size_t k = 0; k < n; ++k) {
    mx += x[k];
    my += y[k];
  }
  mx /= static_cast<double>(n);
  my /= static_cast<double>(n);
  double sxx = 0, sxy = 0;
  for (size_t k = 0; k < n; ++k) {
    sxx += (x[k] - mx) * (x[k] - mx);
    sxy += (x[k] - mx) * (y[k] - my);
  }
  if (!(sxx > 0.0)) throw ctl::ParameterError("fit_line: needs two different x");
  LineFit L;
  L.slope = sxy / sxx;
  L.intercept = my - L.slope * mx;
  double s = 0;
  for (size_t k = 0; k < n; ++k) {
    const double e = y[k] - (L.slope * x[k] + L.intercept);
    s += e * e;
  }
  L.rms_residual = std::sqrt(s / static_cast<double>(n));
  return L;
}

double damping_from_overshoot(double overshoot) {
  if (!(overshoot > 0.0 && overshoot < 1.0)) return kNaN;
  const double l = std::log(overshoot);
  return -l / std::sqrt(kPi * kPi + l * l);
}

double sampled_overshoot(double c1, const StepModel& M) {
  const double Ts = M.sample_time_s, kp = M.kp, g = M.gravity_m_s2, a = M.a_m;
  const bool linear = std::isnan(a);
  constexpr int kSub = 20;
  const double h = Ts / kSub;
  std::vector<double> ys(static_cast<size_t>(std::max(0L, M.samples)));
  if (ys.empty() || !(M.to_m != M.from_m)) return kNaN;
  double y = M.from_m, v = 0.0;
  for (auto& out : ys) {
    out = y;
    const double w = kp * (M.to_m - y) + g;   // the held command, per unit of m·b·(y_k + a)⁴
    const double sk = y + a;
    auto acc = [&](double yy, double vv) {
      if (linear) return -c1 * vv + (w - g);
      const double r = sk / (yy + a), r2 = r * r;
      return -c1 * vv - g + w * r2 * r2;
    };
    for (int j = 0; j < kSub; ++j) {   // RK4 on (y, v)
      const double k1y = v, k1v = acc(y, v);
      const double k2y = v + 0.5 * h * k1v, k2v = acc(y + 0.5 * h * k1y, k2y);
      const double k3y = v + 0.5 * h * k2v, k3v = acc(y + 0.5 * h * k2y, k3y);
      const double k4y = v + h * k3v, k4v = acc(y + h * k3y, k4y);
      y += h / 6.0 * (k1y + 2 * k2y + 2 * k3y + k4y);
      v += h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v);
    }
  }
  const std::vector<double> s = smooth(ys, M.smoothing);
  const double dir = M.to_m > M.from_m ? 1.0 : -1.0;
  double peak = s.front();
  for (double x : s)
    if (dir * x > dir * peak) peak = x;
  return (peak - M.to_m) / (M.to_m - M.from_m);
}

double c1_from_sampled_overshoot(double overshoot, const StepModel& M) {
  if (!std::isfinite(overshoot)) return kNaN;
  double lo = 0.0, hi = 4.0 * std::sqrt(M.kp);
  const double f_lo = sampled_overshoot(lo, M) - overshoot;
  const double f_hi = sampled_overshoot(hi, M) - overshoot;
  if (!(f_lo >= 0.0 && f_hi <= 0.0)) return kNaN;
  for (int it = 0; it < 100 && hi - lo > 1e-9 * (1.0 + hi); ++it) {
    const double mid = 0.5 * (lo + hi);
    if (sampled_overshoot(mid, M) - overshoot > 0.0) lo = mid;
    else hi = mid;
  }
  return 0.5 * (lo + hi);
}

CancellingLawController::CancellingLawController(double mass_kg, double gravity_m_s2, double a_m, double b_V_N_m4,
                                                 double kp, double sample_time_s, double output_min, double output_max)
    : Controller(sample_time_s, output_min, output_max),
      mb_(mass_kg * b_V_N_m4), g_(gravity_m_s2), a_(a_m), kp_(kp) {
  for (double v : {mass_kg, gravity_m_s2, a_m, b_V_N_m4, kp})
    if (!std::isfinite(v)) throw ctl::ParameterError("cancelling law: every parameter must be finite");
  if (!(mass_kg > 0.0) || !(b_V_N_m4 > 0.0)) throw ctl::ParameterError("cancelling law: mass_kg and b_V_N_m4 must be > 0");
  if (!(kp > 0.0)) throw ctl::ParameterError("kp = " + num_text(kp) + ": must be a finite number > 0");
}

void CancellingLawController::reset() { last_ = finish(0.0); }

ctl::Command CancellingLawController::step(const ctl::Measurement& m, double reference_m) {
  if (!std::isfinite(m.gap_m) || !std::isfinite(reference_m)) {
    ctl::Command c = last_;
    c.status = ctl::StepStatus::invalid_measurement;
    return c;
  }
  const double s = m.gap_m + a_;
  const double s2 = s * s;
  last_ = finish(mb_ * s2 * s2 * (kp_ * (reference_m - m.gap_m) + g_));
  return last_;
}

json run_identification(const json& document) {
  Parsed P = parse(document);
  json warnings = json::array();
  json body;
  const std::string& t = P.setup.type;
  if (t == "equilibrium-sweep") body = equilibrium_sweep(P, warnings);
  else if (t == "amplifier-map") body = amplifier_map(P, warnings);
  else if (t == "static-sweep") body = static_sweep(P, warnings);
  else body = c1_step(P, warnings);
  json out = {{"document", P.expanded}};
  for (auto it = body.begin(); it != body.end(); ++it) out[it.key()] = it.value();
  out["warnings"] = warnings;
  return out;
}

}  // namespace maglev::sim
