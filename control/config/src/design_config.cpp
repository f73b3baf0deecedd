// `maglev-lab design`: linearization, poles and gains of the requested designs, as JSON.
#include "maglev/config/design.h"

#include "maglev/config/issues.h"

#include "maglev/config/experiment.h"
#include "maglev/control/analysis.h"
#include "maglev/control/discretize.h"
#include "maglev/control/lqr.h"
#include "maglev/control/nominal_model.h"
#include "maglev/control/place.h"
#include "maglev/control/transfer_function.h"

#include <algorithm>

namespace maglev::config {

namespace ctl = maglev::control;

namespace {

ctl::ComplexVector sorted(ctl::ComplexVector v) {
  std::sort(v.data(), v.data() + v.size(), [](const auto& a, const auto& b) {
    return a.real() != b.real() ? a.real() < b.real() : a.imag() < b.imag();
  });
  return v;
}

json system_json(const ctl::StateSpace& s) {
  return {{"A", to_json(s.A)}, {"B", to_json(s.B)}, {"C", to_json(s.C)}, {"D", to_json(s.D)}};
}

// The system to design for: a preset's linearization at the operating point (gap-first states),
// or a system given as {A, B, C, D}. Adds "preset" and "operating_point" to out for a preset.
struct DesignSystem {
  ctl::StateSpace sys;
  std::vector<std::string> state_names;
};

void read_preset_system(const json& plant, const json* op, DesignSystem& ds, json& out, Issues& issues) {
  ObjectReader p(plant, "plant", issues);
  std::vector<std::string> presets(ctl::preset_names().begin(), ctl::preset_names().end());
  const std::string preset = p.choice("preset", presets, std::nullopt);
  const json* params = p.get("parameters");
  p.finish();
  if (preset.empty()) return;
  auto model = ctl::make_nominal_model(preset);
  if (params) {
    if (!params->is_object()) issues.add("plant.parameters", params, "must be a JSON object");
    else
      for (auto it = params->begin(); it != params->end(); ++it) {
        const double v = ObjectReader::check_number(it.value(), "plant.parameters." + it.key(), any(), issues);
        if (std::isnan(v)) continue;
        try {
          model->set(it.key(), v);
        } catch (const ctl::ParameterError& e) {
          issues.add("plant.parameters." + it.key(), &it.value(), e.what());
        }
      }
  }
  double gap = model->operating_gap_m();
  if (op) {
    ObjectReader o(*op, "operating_point", issues);
    gap = o.number("gap_m", gap, between(model->gap_min_m(), model->gap_max_m()));
    o.finish();
  }
  if (!issues.empty()) return;
  try {
    const ctl::Equilibrium eq = model->equilibrium(gap);
    const auto order = ctl::gap_first_order(*model);
    ds.sys = ctl::to_gap_first(model->linearize(eq.x, eq.u).sys, order);
    for (int k : order) ds.state_names.push_back(model->state_names()[static_cast<size_t>(k)]);
    json state = json::object();
    for (int k = 0; k < model->states(); ++k) state[model->state_names()[static_cast<size_t>(k)]] = eq.x(k);
    out["preset"] = preset;
    out["operating_point"] = {{"gap_m", gap}, {"state", state}, {"input", eq.u}, {"input_unit", model->input_unit()}};
  } catch (const ctl::ParameterError& e) {
    issues.add("operating_point.gap_m", op ? &(*op)["gap_m"] : nullptr, e.what());
  }
}

void read_given_system(const json& system, const json* op, DesignSystem& ds, Issues& issues) {
  if (op) issues.add("operating_point", op, "applies to a plant preset only, not to a given system");
  ObjectReader s(system, "system", issues);
  std::optional<ctl::Matrix> m[4];
  const char* keys[4] = {"A", "B", "C", "D"};
  for (int k = 0; k < 4; ++k)
    if (const json* v = s.get(keys[k])) m[k] = read_matrix(*v, s.child(keys[k]), issues);
    else if (k < 3) issues.add(s.child(keys[k]), nullptr, "is required: a matrix (array of rows)");
  s.finish();
  if (!(m[0] && m[1] && m[2])) return;
  ds.sys.A = *m[0];
  ds.sys.B = *m[1];
  ds.sys.C = *m[2];
  ds.sys.D = m[3] ? *m[3] : ctl::Matrix::Zero(ds.sys.C.rows(), ds.sys.B.cols());
  try {
    ds.sys.validate();
    for (int k = 0; k < ds.sys.states(); ++k) ds.state_names.push_back("x" + std::to_string(k));
  } catch (const ctl::DesignError& e) {
    issues.add("system", &system, e.what());
  }
}

// The linearization and its analysis: poles, controllability, observability, the transfer
// function and zeros of a SISO system, and the ZOH discretization at Ts > 0.
json linearization_json(const DesignSystem& ds, double Ts) {
  const ctl::StateSpace& sys = ds.sys;
  json lin = system_json(sys);
  lin["states"] = ds.state_names;
  lin["poles"] = to_json(sorted(ctl::poles(sys)));
  lin["controllable"] = ctl::is_controllable(sys.A, sys.B);
  lin["observable"] = ctl::is_observable(sys.A, sys.C);
  if (sys.inputs() == 1 && sys.outputs() == 1) {
    const ctl::TransferFunction tf = ctl::ss2tf(sys);
    lin["transfer_function"] = {{"num", to_json(tf.num)}, {"den", to_json(tf.den)}};
    lin["zeros"] = to_json(sorted(ctl::zeros(sys)));
  }
  if (Ts > 0.0) {
    const ctl::StateSpace d = ctl::c2d(sys, Ts, ctl::Discretization::zoh);
    json dj = system_json(d);
    dj["sample_time_s"] = Ts;
    dj["poles"] = to_json(sorted(ctl::poles(d)));
    lin["discrete_zoh"] = dj;
  }
  return lin;
}

// One design of the document's "designs": what each method reads and gives.
struct DesignCase {
  ObjectReader& d;
  const DesignSystem& ds;
  const ctl::Matrix& A;   // the system's, augmented with the integral when asked
  const ctl::Matrix& B;
  double Ts;
  json& res;
  Issues& issues;
  size_t before;          // issues before this design: it is computed only when it added none
  bool clean() const { return issues.size() == before; }
};

void design_lqr(DesignCase& c, const std::string& method) {
  const auto n = c.A.rows();
  ctl::Matrix Q, R;
  if (const json* q = c.d.get("Q")) {
    if (q->is_array() && !q->empty() && (*q)[0].is_array()) {
      if (auto m = read_matrix(*q, c.d.child("Q"), c.issues)) Q = *m;
    } else if (auto v = read_vector(*q, c.d.child("Q"), c.issues, static_cast<size_t>(n), non_negative())) {
      Q = v->asDiagonal();
    }
  } else {
    c.issues.add(c.d.child("Q"), nullptr, "is required: " + std::to_string(n) + " diagonal weights or a matrix");
  }
  if (const json* r = c.d.get("R")) {
    if (r->is_number()) {
      const double rv = ObjectReader::check_number(*r, c.d.child("R"), any(), c.issues);
      R = ctl::Matrix::Constant(1, 1, rv);
    } else if (auto m = read_matrix(*r, c.d.child("R"), c.issues)) {
      R = *m;
    }
  } else {
    R = ctl::Matrix::Identity(c.B.cols(), c.B.cols());
  }
  c.d.finish();
  if (!c.clean()) return;
  ctl::LqrResult lr;
  if (method == "lqr") {
    lr = ctl::lqr(c.A, c.B, Q, R);
  } else {
    if (!(c.Ts > 0.0)) throw ctl::DesignError("dlqr needs sample_time_s > 0 at the top of the document");
    ctl::StateSpace cs;
    cs.A = c.A;
    cs.B = c.B;
    cs.C = ctl::Matrix::Identity(n, n);
    cs.D = ctl::Matrix::Zero(n, c.B.cols());
    const ctl::StateSpace dz = ctl::c2d(cs, c.Ts, ctl::Discretization::zoh);
    lr = ctl::dlqr(dz.A, dz.B, Q, R);
  }
  c.res["K"] = to_json(lr.K);
  c.res["S"] = to_json(lr.S);
  c.res["closed_loop_poles"] = to_json(sorted(lr.closed_loop_poles));
}

std::optional<ctl::ComplexVector> design_poles(DesignCase& c, const std::string& missing) {
  std::optional<ctl::ComplexVector> poles;
  if (const json* p = c.d.get("poles")) poles = read_poles(*p, c.d.child("poles"), c.issues);
  else c.issues.add(c.d.child("poles"), nullptr, missing);
  c.d.finish();
  if (!c.clean()) poles.reset();
  return poles;
}

void design_place(DesignCase& c, const std::string&) {
  const auto poles = design_poles(c, "is required: " + std::to_string(c.A.rows()) + " poles, each a number or [re, im]");
  if (!poles) return;
  const ctl::PlaceResult pr = ctl::place(c.A, c.B, *poles);
  c.res["K"] = to_json(pr.K);
  c.res["closed_loop_poles"] = to_json(sorted(pr.closed_loop_poles));
}

void design_observer(DesignCase& c, const std::string& method) {
  const auto poles = design_poles(c, "is required: the observer poles, each a number or [re, im]");
  if (!poles) return;
  const ctl::StateSpace& sys = c.ds.sys;
  if (method == "observer") {
    const ctl::ObserverResult o = ctl::observer_gain(sys.A, sys.C, *poles);
    c.res["L"] = to_json(o.L);
    c.res["observer_poles"] = to_json(sorted(o.observer_poles));
    return;
  }
  const ctl::ReducedObserverResult o = ctl::reduced_order_observer(sys.A, sys.B, 1, *poles);
  c.res["measured_states"] = json::array({c.ds.state_names.front()});
  c.res["L"] = to_json(o.L);
  c.res["M"] = to_json(o.M);
  c.res["N"] = to_json(o.N);
  c.res["P"] = to_json(o.P);
  c.res["observer_poles"] = to_json(sorted(o.observer_poles));
}

// designs[i]: its method, integral action, and the method's design.
json run_one_design(const json& design, const std::string& path, const DesignSystem& ds, double Ts, Issues& issues) {
  ObjectReader d(design, path, issues);
  if (!d.ok()) return nullptr;
  const std::string method = d.choice("method", {"lqr", "dlqr", "place", "observer", "reduced-observer"}, std::nullopt);
  json res = {{"method", method}};
  bool integral = false;
  if (method == "lqr" || method == "dlqr" || method == "place")
    if (const json* v = d.get("integral_action")) {
      if (!v->is_boolean()) issues.add(d.child("integral_action"), v, "must be true or false");
      else integral = v->get<bool>();
    }
  ctl::Matrix A = ds.sys.A, B = ds.sys.B;
  if (integral) {
    auto aug = ctl::with_integral(ds.sys);
    A = std::move(aug.A);
    B = std::move(aug.B);
  }
  res["integral_action"] = integral;
  DesignCase c{d, ds, A, B, Ts, res, issues, issues.size()};
  try {
    if (method == "lqr" || method == "dlqr") design_lqr(c, method);
    else if (method == "place") design_place(c, method);
    else if (method == "observer" || method == "reduced-observer") design_observer(c, method);
    else d.finish();
  } catch (const ctl::DesignError& e) {
    json v = design;
    issues.add(path, &v, std::string("no solution: ") + e.what());
  }
  return res;
}

}  // namespace

json run_design(const json& document) {
  Issues issues;
  ObjectReader top(document, "", issues);
  if (!top.ok()) issues.throw_if_any();
  json out = json::object();
  DesignSystem ds;
  const json* plant = top.get("plant");
  const json* system = top.get("system");
  const json* op = top.get("operating_point");
  if (plant && system) issues.add("system", system, "give either plant or system, not both");
  if (!plant && !system) issues.add("plant", nullptr, "is required: {\"preset\": ...} (or give \"system\": {A, B, C, D})");
  if (plant && !system) read_preset_system(*plant, op, ds, out, issues);
  else if (system) read_given_system(*system, op, ds, issues);
  const double Ts = top.number("sample_time_s", 0.0, non_negative());
  const json* designs = top.get("designs");
  top.finish();
  issues.throw_if_any();

  out["linearization"] = linearization_json(ds, Ts);
  json results = json::array();
  if (designs) {
    if (!designs->is_array()) {
      issues.add("designs", designs,
                 "must be an array of designs ({\"method\": \"lqr\" | \"dlqr\" | \"place\" | \"observer\" | "
                 "\"reduced-observer\", ...})");
      issues.throw_if_any();
    }
    for (size_t i = 0; i < designs->size(); ++i) {
      json res = run_one_design((*designs)[i], index_path("designs", i), ds, Ts, issues);
      if (!res.is_null()) results.push_back(res);
    }
  }
  issues.throw_if_any();
  out["designs"] = results;
  return out;
}

}  // namespace maglev::config
