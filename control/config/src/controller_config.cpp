// The controller part of an experiment document → control::Controller, and the papers'
// named designs ("from_paper" shortcuts).
#include "maglev/config/issues.h"

#include "maglev/config/controller_schema.h"
#include "maglev/config/experiment.h"
#include "maglev/control/feedback_linearization.h"
#include "maglev/control/linear_controller.h"
#include "maglev/control/lqr_integral_observer.h"
#include "maglev/control/open_loop.h"
#include "maglev/control/pid_controller.h"
#include "maglev/control/place.h"
#include "maglev/control/state_feedback.h"

#include <map>

namespace maglev::config {

namespace ctl = maglev::control;

json paper_designs(const std::string& preset) {
  if (preset == "cauca-lowcost") {
    auto pd = [](const char* name, double offset, double Kp, double Td, const char* src) {
      return json{{"type", "pd"}, {"name", name}, {"source", src},
                  {"parameters", {{"offset", offset}, {"Kp", Kp}, {"Td_s", Td}, {"error_unit", "cm"}}}};
    };
    return json::array({pd("table-2", 0.0, -3.35, 0.1354, "seed 000, Table 2 (PID Tuner on the linear model)"),
                        pd("table-3", 0.291, -0.58, 0.05, "seed 000, Table 3 (Simulink model with limits)"),
                        pd("table-4", 0.295, -0.643, 0.079, "seed 000, Table 4 (tuned on the rig)")});
  }
  if (preset == "ecp-730") {
    json fl = {{"k1", 1344.0}, {"k2", 100.0}, {"h1", 190.0}, {"h2", 8360.0}};
    json pi = fl;
    pi["kp"] = 9.751;
    pi["ki"] = 59.96;
    json sw = pi;
    sw["lead_gain"] = 18.8286;
    sw["lead_zero_rad_s"] = 50.55;
    sw["lead_pole_rad_s"] = 100.0;
    sw["e_band_m"] = 4e-4;
    sw["de_band_m_per_s"] = 1e-3;
    return json::array({
        {{"type", "feedback-linearization"}, {"name", "paper"}, {"source", "seed 001, eq. 9-10 and observer eq. 14"}, {"parameters", fl}},
        {{"type", "fl-pi"}, {"name", "paper"}, {"source", "seed 001, eq. 17"}, {"parameters", pi}},
        {{"type", "fl-switched"}, {"name", "paper"}, {"source", "seed 001, eq. 18-19"}, {"parameters", sw}}});
  }
  if (preset == "quanser-maglev") {
    // Seed 002 gives its weights without units. Read in SI they put CORi's integral pole at
    // -0.026 rad/s and the ball barely follows the paper's own steps; read with the position in
    // mm (z and x_i in mm, v in mm/s, the current in A) they give the paper's figures and Table
    // III's ranking under model error (PLANTS.md, "Which units the paper's weights are in").
    // `cori` and `crem` are that reading written as SI weights (a weight on mm is 1e6 times the
    // weight on m); `cori-si` and `crem-si` the literal SI reading.
    const json observer = {{-160.0, 100.0}, {-160.0, -100.0}};
    auto cori = [&](const char* name, json Q, const std::string& src) {
      return json{{"type", "lqr-integral-observer"}, {"name", name}, {"source", src},
                  {"parameters", {{"Q", std::move(Q)}, {"R", 1.0}, {"observer_poles", observer}}}};
    };
    auto crem = [](const char* name, json Q, const std::string& src) {
      return json{{"type", "state-feedback"}, {"name", name}, {"source", src},
                  {"parameters", {{"Q", std::move(Q)}, {"R", 1.0}, {"velocity_filter_tau_s", 0.004},
                                  {"reference_form", "equilibrium"}}}};
    };
    return json::array({
        cori("cori", {1e8, 1.0, 1e6, 1e9}, "seed 002, CORi (Table II), Q = diag(100, 1, 1, 1000) with the position in mm"),
        cori("cori-si", {100.0, 1.0, 1.0, 1000.0},
             "seed 002, CORi (Table II), Q = diag(100, 1, 1, 1000) read in SI (integral pole -0.026 rad/s: the ball barely moves)"),
        crem("crem", {1e9, 1.0, 1e6}, "seed 002, CREM baseline, Q = diag(1000, 1, 1) with the position in mm"),
        crem("crem-si", {1000.0, 1.0, 1.0}, "seed 002, CREM baseline, Q = diag(1000, 1, 1) read in SI")});
  }
  return json::array();
}

namespace {

double error_scale(const std::string& unit) {
  if (unit == "cm") return 100.0;
  if (unit == "mm") return 1000.0;
  return 1.0;
}

struct Limits {
  double min, max;
};

// A parameter's limits from the table (controller_schema.h).
Range range_of(const ControllerParameter& p) {
  Range r;
  if (p.min) {
    r.min = *p.min;
    r.min_open = p.min_exclusive;
  }
  if (p.max) {
    r.max = *p.max;
    r.max_open = p.max_exclusive;
  }
  return r;
}

const ControllerParameter& param(const ControllerType& t, const std::string& name) {
  for (const auto& p : t.parameters)
    if (p.name == name) return p;
  throw std::logic_error("controller parameter table: " + t.type + " has no " + name);
}

std::optional<double> number_default(const ControllerParameter& p) {
  if (p.default_value.is_number()) return p.default_value.get<double>();
  return std::nullopt;
}

// output_min/output_max, defaulting to the actuator range and refused outside it (the table's
// limits), output_min below output_max.
Limits read_limits(ObjectReader& r, const ControllerType& t, json& out, Issues& issues) {
  const auto& pmin = param(t, "output_min");
  const auto& pmax = param(t, "output_max");
  const double lo = r.number("output_min", number_default(pmin), range_of(pmin));
  const double hi = r.number("output_max", number_default(pmax), range_of(pmax));
  if (!std::isnan(lo) && !std::isnan(hi) && !(lo < hi))
    issues.add(r.child("output_min"), &out, "must be below output_max (" + num_text(hi) + ")");
  out["output_min"] = lo;
  out["output_max"] = hi;
  return {lo, hi};
}

// Q as n diagonal weights (each within the table's limits) or an n×n matrix.
void read_weights(ObjectReader& r, const ControllerParameter& spec, ctl::Vector& diag, ctl::Matrix& full, json& out,
                  Issues& issues) {
  const std::string& key = spec.name;
  const auto n = static_cast<Eigen::Index>(spec.length.value_or(0));
  const json* q = r.get(key);
  if (!q) {
    issues.add(r.child(key), nullptr, "is required: " + std::to_string(n) + " diagonal weights or an " +
                                          std::to_string(n) + "x" + std::to_string(n) + " matrix");
    return;
  }
  if (q->is_array() && !q->empty() && (*q)[0].is_array()) {
    auto m = read_matrix(*q, r.child(key), issues);
    if (m && (m->rows() != n || m->cols() != n))
      issues.add(r.child(key), q, "must be " + std::to_string(n) + "x" + std::to_string(n) + " (the state is " +
                                      std::to_string(n) + " long), got " + std::to_string(m->rows()) + "x" +
                                      std::to_string(m->cols()));
    else if (m) full = *m;
  } else {
    auto v = read_vector(*q, r.child(key), issues, static_cast<size_t>(n), range_of(spec));
    if (v) diag = *v;
  }
  out[key] = *q;
}

void require_preset(const ControllerType& t, const ctl::NominalModel& model, const std::string& path, Issues& issues) {
  for (const auto& p : t.presets)
    if (p == model.preset()) return;
  json type = t.type;
  issues.add(path + ".type", &type, "is designed for preset " + join(t.presets) + " (its force law); this experiment's preset is " +
                                        model.preset());
}

// A gain by pole placement on the linearization at `gap` in gap-first coordinates, augmented
// with the integral of r − y for the integral law (the coordinates the laws use).
ctl::Matrix placed_gain(const ctl::NominalModel& model, double gap, bool integral, const ctl::ComplexVector& poles) {
  const ctl::Equilibrium eq = model.equilibrium(gap);
  const ctl::StateSpace sys = ctl::to_gap_first(model.linearize(eq.x, eq.u).sys, ctl::gap_first_order(model));
  if (!integral) return ctl::place(sys.A, sys.B, poles).K;
  const ctl::IntegralAugmented aug = ctl::with_integral(sys);
  return ctl::place(aug.A, aug.B, poles).K;
}

// The gain of a designed law: K given ("gains"), poles given ("place"), else Q and R ("lqr").
void read_gain(ObjectReader& r, const ControllerType& t, const ctl::NominalModel& model, double gap, bool integral,
               std::optional<ctl::Matrix>& K, ctl::Vector& Q, ctl::Matrix& Q_full, double& R, json& out, Issues& issues) {
  const auto& kspec = param(t, "K");
  const auto& pspec = param(t, "poles");
  if (const json* k = r.get("K")) {
    auto v = read_vector(*k, r.child("K"), issues, kspec.length, range_of(kspec));
    if (v) K = ctl::Matrix(v->transpose());
    out["K"] = *k;
  } else if (const json* pl = r.get("poles")) {
    auto poles = read_poles(*pl, r.child("poles"), issues);
    out["poles"] = *pl;
    if (poles && pspec.length && static_cast<size_t>(poles->size()) != *pspec.length) {
      issues.add(r.child("poles"), pl, "must have " + std::to_string(*pspec.length) + " poles (one per state" +
                                           std::string(integral ? " and the integral" : "") + ")");
    } else if (poles && !std::isnan(gap)) {
      try {
        K = placed_gain(model, gap, integral, *poles);
      } catch (const ctl::DesignError& e) {
        issues.add(r.child("poles"), pl, std::string("no design: ") + e.what());
      } catch (const ctl::ParameterError& e) {
        issues.add(r.child("operating_gap_m"), nullptr, e.what());
      }
    }
  } else {
    read_weights(r, param(t, "Q"), Q, Q_full, out, issues);
    const auto& rspec = param(t, "R");
    R = r.number("R", number_default(rspec), range_of(rspec));
    out["R"] = R;
  }
}

// What every law's builder reads with: the parameters (the paper's design overlaid with the
// document's), the expanded parameters written as they are read, the law's row of the parameter
// table, and the model and sample time.
struct LawReader {
  ObjectReader& r;
  json& out;
  const ControllerType& spec;
  const ctl::NominalModel& model;
  double Ts;
  const json& params;
  const std::string& ppath;
  Issues& issues;
  std::unique_ptr<ctl::Controller> result;

  // A number with its default and limits from the table.
  double num(const std::string& key) {
    const auto& p = param(spec, key);
    const double v = r.number(key, number_default(p), range_of(p));
    out[key] = v;
    return v;
  }
  // A choice with its default from the table.
  std::string pick(const std::string& key) {
    const auto& p = param(spec, key);
    const std::string v = r.choice(key, p.choices, p.default_value.is_string()
                                                       ? std::optional<std::string>(p.default_value.get<std::string>())
                                                       : std::nullopt);
    out[key] = v;
    return v;
  }
  Limits limits() { return read_limits(r, spec, out, issues); }
  // Builds the law when nothing was refused; a design or parameter error is one more issue.
  template <class Make>
  void build(Make&& make) {
    if (!issues.empty()) return;
    try {
      result = make();
    } catch (const ctl::ParameterError& e) {
      issues.add(ppath, &params, e.what());
    } catch (const ctl::DesignError& e) {
      issues.add(ppath, &params, std::string("no design: ") + e.what());
    }
  }
};

void build_pid(LawReader& L, const std::string& type) {
  ctl::PidParams p;
  p.sample_time_s = L.Ts;
  p.Kp = L.num("Kp");
  p.Td_s = L.num("Td_s");
  if (type == "pid") p.Ti_s = L.num("Ti_s");
  p.offset = L.num("offset");
  p.error_scale = error_scale(L.pick("error_unit"));
  p.derivative_on = L.pick("derivative_on") == "measurement" ? ctl::DerivativeOn::measurement : ctl::DerivativeOn::error;
  p.derivative_filter_s = L.num("derivative_filter_s");
  if (type == "pid") {
    const std::string aw = L.pick("anti_windup");
    p.anti_windup = aw == "none" ? ctl::AntiWindup::none
                    : aw == "back-calculation" ? ctl::AntiWindup::back_calculation
                                               : ctl::AntiWindup::clamping;
    p.tracking_time_s = L.num("tracking_time_s");
  }
  const Limits l = L.limits();
  p.output_min = l.min;
  p.output_max = l.max;
  L.build([&] { return std::make_unique<ctl::PidController>(p, type); });
}

void build_feedback_linearization(LawReader& L, const std::string& type) {
  ctl::FeedbackLinearizationParams p;
  p.sample_time_s = L.Ts;
  if (L.model.preset() == "ecp-730") {
    p.mass_kg = L.model.get("mass_kg");
    p.gravity_m_s2 = L.model.get("gravity_m_s2");
    p.a_m = L.model.get("a_m");
    p.b_V_N_m4 = L.model.get("b_V_N_m4");
    p.c1_per_s = L.model.get("c1_per_s");
  }
  p.k1 = L.num("k1");
  p.k2 = L.num("k2");
  p.h1 = L.num("h1");
  p.h2 = L.num("h2");
  ctl::FlMode mode = ctl::FlMode::fl;
  if (type != "feedback-linearization") {
    mode = type == "fl-pi" ? ctl::FlMode::fl_pi : ctl::FlMode::fl_switched;
    p.kp = L.num("kp");
    p.ki = L.num("ki");
  }
  if (type == "fl-switched") {
    p.lead_gain = L.num("lead_gain");
    p.lead_zero_rad_s = L.num("lead_zero_rad_s");
    p.lead_pole_rad_s = L.num("lead_pole_rad_s");
    p.e_band_m = L.num("e_band_m");
    p.de_band_m_per_s = L.num("de_band_m_per_s");
  }
  const Limits l = L.limits();
  p.output_min = l.min;
  p.output_max = l.max;
  L.build([&] { return std::make_unique<ctl::FeedbackLinearizationController>(p, mode); });
}

void build_lqr_integral_observer(LawReader& L, const std::string&) {
  ctl::LqrIntegralObserverParams p;
  p.sample_time_s = L.Ts;
  const auto n = static_cast<Eigen::Index>(param(L.spec, "observer_poles").length.value_or(0)) + 1;
  p.operating_gap_m = L.num("operating_gap_m");
  read_gain(L.r, L.spec, L.model, p.operating_gap_m, true, p.K, p.Q, p.Q_full, p.R, L.out, L.issues);
  if (const json* op = L.r.get("observer_poles")) {
    auto poles = read_poles(*op, L.r.child("observer_poles"), L.issues);
    if (poles && poles->size() != n - 1)
      L.issues.add(L.r.child("observer_poles"), op, "must have " + std::to_string(n - 1) +
                                                        " poles (one per unmeasured state of " + L.model.preset() + ")");
    else if (poles) p.observer_poles = *poles;
    L.out["observer_poles"] = *op;
  } else {
    L.issues.add(L.r.child("observer_poles"), nullptr,
                 "is required: " + std::to_string(n - 1) + " poles, each a number or [re, im]");
  }
  const Limits l = L.limits();
  p.output_min = l.min;
  p.output_max = l.max;
  L.build([&] { return std::make_unique<ctl::LqrIntegralObserverController>(L.model, p); });
}

void build_state_feedback(LawReader& L, const std::string&) {
  ctl::StateFeedbackParams p;
  p.sample_time_s = L.Ts;
  p.operating_gap_m = L.num("operating_gap_m");
  read_gain(L.r, L.spec, L.model, p.operating_gap_m, false, p.K, p.Q, p.Q_full, p.R, L.out, L.issues);
  p.velocity_filter_tau_s = L.num("velocity_filter_tau_s");
  p.reference_form = L.pick("reference_form") == "error" ? ctl::ReferenceForm::error : ctl::ReferenceForm::equilibrium;
  const Limits l = L.limits();
  p.output_min = l.min;
  p.output_max = l.max;
  L.build([&] { return std::make_unique<ctl::StateFeedbackController>(L.model, p); });
}

// The common parameters of the two linear laws.
ctl::LinearControllerParams linear_params(LawReader& L, double* dt) {
  ctl::LinearControllerParams p;
  p.sample_time_s = L.Ts;
  p.offset = L.num("offset");
  p.error_scale = error_scale(L.pick("error_unit"));
  const std::string domain = L.pick("domain");
  p.method = L.pick("discretization") == "zoh" ? ctl::Discretization::zoh : ctl::Discretization::tustin;
  *dt = domain == "discrete" ? L.Ts : 0.0;
  return p;
}

// Strips leading zeros of num and den, and refuses an improper or all-zero function.
void check_proper(LawReader& L, ctl::TransferFunction& tf) {
  auto degree = [](const ctl::Vector& c) {
    Eigen::Index k = 0;
    while (k < c.size() && c(k) == 0.0) ++k;
    return k == c.size() ? Eigen::Index(-1) : c.size() - 1 - k;
  };
  const auto dn = degree(tf.num), dd = degree(tf.den);
  if (dd < 0) {
    L.issues.add(L.r.child("den"), &L.params["den"], "must not be all zeros");
  } else if (dn > dd) {
    L.issues.add(L.r.child("num"), &L.params["num"],
                 "improper transfer function: numerator degree " + std::to_string(dn) + " exceeds denominator degree " +
                     std::to_string(dd) + " (a controller must be proper)");
  } else {
    tf.den = tf.den.tail(dd + 1).eval();
    if (dn >= 0) tf.num = tf.num.tail(dn + 1).eval();
    else tf.num = ctl::Vector::Zero(1);
  }
}

void build_transfer_function(LawReader& L, const std::string&) {
  double dt = 0.0;
  ctl::LinearControllerParams p = linear_params(L, &dt);
  ctl::TransferFunction tf;
  tf.dt = dt;
  bool good = true;
  for (const char* key : {"num", "den"}) {
    const json* v = L.r.get(key);
    if (!v) {
      L.issues.add(L.r.child(key), nullptr, "is required: coefficients in descending powers");
      good = false;
      continue;
    }
    auto c = read_vector(*v, L.r.child(key), L.issues);
    if (!c || c->size() == 0) {
      if (c) L.issues.add(L.r.child(key), v, "must have at least one coefficient");
      good = false;
      continue;
    }
    (std::string(key) == "num" ? tf.num : tf.den) = *c;
    L.out[key] = *v;
  }
  if (good) check_proper(L, tf);
  L.pick("input");
  const Limits l = L.limits();
  p.output_min = l.min;
  p.output_max = l.max;
  L.build([&] { return std::make_unique<ctl::LinearController>(tf, p); });
}

// A matrix's shape for messages: "2x3".
std::string shape(const ctl::Matrix& m) { return std::to_string(m.rows()) + "x" + std::to_string(m.cols()); }

void build_state_space(LawReader& L, const std::string&) {
  double dt = 0.0;
  ctl::LinearControllerParams p = linear_params(L, &dt);
  const std::string input = L.pick("input");
  p.input = input == "error" ? ctl::LinearInput::error : ctl::LinearInput::reference_and_measurement;
  const Eigen::Index m = input == "error" ? 1 : 2;
  ctl::StateSpace sys;
  sys.dt = dt;
  std::optional<ctl::Matrix> mats[4];
  const char* keys[4] = {"A", "B", "C", "D"};
  for (int k = 0; k < 4; ++k) {
    const json* v = L.r.get(keys[k]);
    if (!v) {
      if (k == 3) continue;   // D defaults to zero
      L.issues.add(L.r.child(keys[k]), nullptr, "is required: a matrix (array of rows)");
      continue;
    }
    mats[k] = read_matrix(*v, L.r.child(keys[k]), L.issues);
    L.out[keys[k]] = *v;
  }
  if (mats[0] && mats[1] && mats[2]) {
    const auto n = mats[0]->rows();
    const std::string nn = std::to_string(n);
    if (mats[0]->cols() != n) L.issues.add(L.r.child("A"), &L.params["A"], "must be square, got " + shape(*mats[0]));
    if (mats[1]->rows() != n || mats[1]->cols() != m)
      L.issues.add(L.r.child("B"), &L.params["B"], "must be " + nn + "x" + std::to_string(m) + " (A is " + nn + "x" + nn +
                                                       ", input " + input + "), got " + shape(*mats[1]));
    if (mats[2]->rows() != 1 || mats[2]->cols() != n)
      L.issues.add(L.r.child("C"), &L.params["C"], "must be 1x" + nn + ", got " + shape(*mats[2]));
    if (!mats[3]) {
      mats[3] = ctl::Matrix::Zero(1, m);
      L.out["D"] = to_json(*mats[3]);
    } else if (mats[3]->rows() != 1 || mats[3]->cols() != m) {
      L.issues.add(L.r.child("D"), &L.params["D"], "must be 1x" + std::to_string(m) + ", got " + shape(*mats[3]));
    }
    sys.A = *mats[0];
    sys.B = *mats[1];
    sys.C = *mats[2];
    sys.D = *mats[3];
  }
  const Limits l = L.limits();
  p.output_min = l.min;
  p.output_max = l.max;
  L.build([&] { return std::make_unique<ctl::LinearController>(sys, p); });
}

void build_open_loop(LawReader& L, const std::string&) {
  const json* prof = L.r.get("profile");
  std::unique_ptr<ctl::Reference> profile;
  if (!prof) {
    L.issues.add(L.r.child("profile"), nullptr,
                 "is required: a command profile, any reference type with unitless fields (e.g. {\"type\": \"constant\", "
                 "\"value\": 0.3})");
  } else {
    try {
      json pe;
      profile = parse_reference(*prof, 0.0, &pe, L.r.child("profile"), "");
      L.out["profile"] = pe;
    } catch (const ConfigError& e) {
      for (const auto& i : e.issues()) L.issues.list().push_back(i);
    }
  }
  const Limits l = L.limits();
  L.build([&] { return std::make_unique<ctl::OpenLoopController>(std::move(profile), L.Ts, l.min, l.max); });
}

// The builder of each law, by type.
using LawBuilder = void (*)(LawReader&, const std::string& type);
LawBuilder builder_of(const std::string& type) {
  static const std::map<std::string, LawBuilder> builders = {
      {"pd", build_pid},
      {"pid", build_pid},
      {"feedback-linearization", build_feedback_linearization},
      {"fl-pi", build_feedback_linearization},
      {"fl-switched", build_feedback_linearization},
      {"lqr-integral-observer", build_lqr_integral_observer},
      {"state-feedback", build_state_feedback},
      {"transfer-function", build_transfer_function},
      {"state-space", build_state_space},
      {"open-loop", build_open_loop},
  };
  auto it = builders.find(type);
  return it == builders.end() ? nullptr : it->second;
}

// The parameters a law is built from: the paper's named design (from_paper), if any, overlaid
// with what the document gives. Sets *from_paper to the design's name when it was found.
json law_parameters(ObjectReader& top, const std::string& type, const ctl::NominalModel& model, std::string* from_paper,
                    Issues& issues) {
  json params = json::object();
  if (const json* fp = top.get("from_paper")) {
    std::vector<std::string> names;
    const json designs = paper_designs(model.preset());
    for (const auto& d : designs)
      if (d["type"] == type) names.push_back(d["name"].get<std::string>());
    bool found = false;
    if (fp->is_string())
      for (const auto& d : designs)
        if (d["type"] == type && d["name"] == *fp) {
          params = d["parameters"];
          *from_paper = fp->get<std::string>();
          found = true;
        }
    if (!found)
      issues.add(top.child("from_paper"), fp,
                 names.empty() ? "preset " + model.preset() + " has no paper design of type " + type
                               : "must be one of " + join(names) + " for a " + type + " on " + model.preset());
  }
  if (const json* given = top.get("parameters")) {
    if (!given->is_object()) {
      issues.add(top.child("parameters"), given, "must be a JSON object");
    } else {
      // A designed law's gain comes one way (controller_schema.cpp, add_gain_designs): K, poles,
      // or the weights Q and R. The way the document's parameters choose replaces the paper
      // design's; two ways in the same parameters are refused.
      static const std::vector<std::vector<std::string>> kinds = {{"K"}, {"poles"}, {"Q", "R"}};
      std::vector<std::size_t> chosen;
      for (std::size_t k = 0; k < kinds.size(); ++k)
        for (const auto& key : kinds[k])
          if (given->contains(key) && (chosen.empty() || chosen.back() != k)) chosen.push_back(k);
      if (chosen.size() > 1) {
        std::vector<std::string> named;
        for (auto k : chosen) named.push_back(k == 2 ? "Q/R" : kinds[k][0]);
        issues.add(top.child("parameters"), given,
                   "gives " + join(named) + ": the gain is designed one way, give K, poles, or Q and R");
      } else if (chosen.size() == 1) {
        for (std::size_t k = 0; k < kinds.size(); ++k)
          if (k != chosen[0])
            for (const auto& key : kinds[k]) params.erase(key);
      }
      for (auto it = given->begin(); it != given->end(); ++it) params[it.key()] = it.value();
    }
  }
  return params;
}

}  // namespace

std::unique_ptr<ctl::Controller> parse_controller(const json& controller, const ctl::NominalModel& model,
                                                  double Ts, json* expanded, const std::string& path) {
  Issues issues;
  ObjectReader top(controller, path, issues);
  if (!top.ok()) issues.throw_if_any();
  const std::vector<ControllerType> table = controller_types(model);
  std::vector<std::string> types;
  for (const auto& t : table) types.push_back(t.type);
  const std::string type = top.choice("type", types, std::nullopt);
  top.get("model");   // read by parse_experiment (the controller's model overrides)
  std::string from_paper;
  const json params = law_parameters(top, type, model, &from_paper, issues);
  top.finish();
  if (type.empty()) issues.throw_if_any();

  const std::string ppath = top.child("parameters");
  json out = json::object();
  ObjectReader r(params, ppath, issues);
  const ControllerType& spec = *find_controller_type(table, type);
  require_preset(spec, model, path, issues);
  LawReader L{r, out, spec, model, Ts, params, ppath, issues, nullptr};
  if (const LawBuilder b = builder_of(type)) b(L, type);
  r.finish();
  issues.throw_if_any();
  if (expanded) {
    json e = {{"type", type}, {"parameters", out}};
    if (!from_paper.empty()) e["from_paper"] = from_paper;
    if (controller.contains("model")) e["model"] = controller["model"];
    *expanded = e;
  }
  return std::move(L.result);
}

}  // namespace maglev::config
