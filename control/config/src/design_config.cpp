// `maglev-lab design`: linearization, poles and gains of the requested designs, as JSON.
#include "maglev/config/design.h"

#include "json_reader.h"

#include "maglev/config/experiment.h"
#include "maglev/control/analysis.h"
#include "maglev/control/discretize.h"
#include "maglev/control/lqr.h"
#include "maglev/control/nominal_model.h"
#include "maglev/control/place.h"
#include "maglev/control/transfer_function.h"

#include <algorithm>

namespace maglev::config {

using namespace detail;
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

// Augments (A, B, C) with the integral of the first output's error: x_i' = r − C x.
void augment(const ctl::StateSpace& s, ctl::Matrix& Aa, ctl::Matrix& Ba) {
  const auto n = s.A.rows();
  Aa = ctl::Matrix::Zero(n + 1, n + 1);
  Aa.topLeftCorner(n, n) = s.A;
  Aa.block(n, 0, 1, n) = -s.C.row(0);
  Ba = ctl::Matrix::Zero(n + 1, s.B.cols());
  Ba.topRows(n) = s.B;
}

}  // namespace

json run_design(const json& document) {
  Issues issues;
  ObjectReader top(document, "", issues);
  if (!top.ok()) issues.throw_if_any();
  json out = json::object();
  ctl::StateSpace sys;
  std::vector<std::string> state_names;
  bool have_system = false;

  const json* plant = top.get("plant");
  const json* system = top.get("system");
  const json* op = top.get("operating_point");
  if (plant && system) issues.add("system", system, "give either plant or system, not both");
  if (!plant && !system) issues.add("plant", nullptr, "is required: {\"preset\": ...} (or give \"system\": {A, B, C, D})");

  if (plant && !system) {
    ObjectReader p(*plant, "plant", issues);
    std::vector<std::string> presets(ctl::preset_names().begin(), ctl::preset_names().end());
    const std::string preset = p.choice("preset", presets, std::nullopt);
    const json* params = p.get("parameters");
    p.finish();
    if (!preset.empty()) {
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
      if (issues.empty()) {
        try {
          const ctl::Equilibrium eq = model->equilibrium(gap);
          const auto order = ctl::gap_first_order(*model);
          sys = ctl::to_gap_first(model->linearize(eq.x, eq.u).sys, order);
          for (int k : order) state_names.push_back(model->state_names()[static_cast<size_t>(k)]);
          json state = json::object();
          for (int k = 0; k < model->states(); ++k) state[model->state_names()[static_cast<size_t>(k)]] = eq.x(k);
          out["preset"] = preset;
          out["operating_point"] = {{"gap_m", gap}, {"state", state}, {"input", eq.u}, {"input_unit", model->input_unit()}};
          have_system = true;
        } catch (const ctl::ParameterError& e) {
          issues.add("operating_point.gap_m", op ? &(*op)["gap_m"] : nullptr, e.what());
        }
      }
    }
  } else if (system) {
    if (op) issues.add("operating_point", op, "applies to a plant preset only, not to a given system");
    ObjectReader s(*system, "system", issues);
    std::optional<ctl::Matrix> m[4];
    const char* keys[4] = {"A", "B", "C", "D"};
    for (int k = 0; k < 4; ++k)
      if (const json* v = s.get(keys[k])) m[k] = read_matrix(*v, s.child(keys[k]), issues);
      else if (k < 3) issues.add(s.child(keys[k]), nullptr, "is required: a matrix (array of rows)");
    s.finish();
    if (m[0] && m[1] && m[2]) {
      sys.A = *m[0];
      sys.B = *m[1];
      sys.C = *m[2];
      sys.D = m[3] ? *m[3] : ctl::Matrix::Zero(sys.C.rows(), sys.B.cols());
      try {
        sys.validate();
        have_system = true;
        for (int k = 0; k < sys.states(); ++k) state_names.push_back("x" + std::to_string(k));
      } catch (const ctl::DesignError& e) {
        issues.add("system", system, e.what());
      }
    }
  }
  const double Ts = top.number("sample_time_s", 0.0, non_negative());
  const json* designs = top.get("designs");
  top.finish();
  issues.throw_if_any();

  // ---- the linearization and its analysis
  json lin = system_json(sys);
  lin["states"] = state_names;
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
  out["linearization"] = lin;
  (void)have_system;

  // ---- the designs
  json results = json::array();
  if (designs) {
    if (!designs->is_array()) {
      issues.add("designs", designs, "must be an array of designs ({\"method\": \"lqr\" | \"dlqr\" | \"place\" | \"observer\" | \"reduced-observer\", ...})");
      issues.throw_if_any();
    }
    for (size_t i = 0; i < designs->size(); ++i) {
      const std::string path = index_path("designs", i);
      ObjectReader d((*designs)[i], path, issues);
      if (!d.ok()) continue;
      const std::string method = d.choice("method", {"lqr", "dlqr", "place", "observer", "reduced-observer"}, std::nullopt);
      json res = {{"method", method}};
      const bool integral = (method == "lqr" || method == "dlqr" || method == "place") && [&] {
        const json* v = d.get("integral_action");
        if (!v) return false;
        if (!v->is_boolean()) {
          issues.add(d.child("integral_action"), v, "must be true or false");
          return false;
        }
        return v->get<bool>();
      }();
      ctl::Matrix A = sys.A, B = sys.B;
      if (integral) augment(sys, A, B);
      const auto n = A.rows();
      res["integral_action"] = integral;
      const size_t before = issues.size();
      try {
        if (method == "lqr" || method == "dlqr") {
          ctl::Matrix Q, R;
          if (const json* q = d.get("Q")) {
            if (q->is_array() && !q->empty() && (*q)[0].is_array()) {
              if (auto m = read_matrix(*q, d.child("Q"), issues)) Q = *m;
            } else if (auto v = read_vector(*q, d.child("Q"), issues, static_cast<size_t>(n), non_negative())) {
              Q = v->asDiagonal();
            }
          } else {
            issues.add(d.child("Q"), nullptr, "is required: " + std::to_string(n) + " diagonal weights or a matrix");
          }
          if (const json* r = d.get("R")) {
            if (r->is_number()) {
              const double rv = ObjectReader::check_number(*r, d.child("R"), any(), issues);
              R = ctl::Matrix::Constant(1, 1, rv);
            } else if (auto m = read_matrix(*r, d.child("R"), issues)) {
              R = *m;
            }
          } else {
            R = ctl::Matrix::Identity(B.cols(), B.cols());
          }
          d.finish();
          if (issues.size() == before) {
            ctl::LqrResult lr;
            if (method == "lqr") {
              lr = ctl::lqr(A, B, Q, R);
            } else {
              if (!(Ts > 0.0)) throw ctl::DesignError("dlqr needs sample_time_s > 0 at the top of the document");
              ctl::StateSpace c;
              c.A = A;
              c.B = B;
              c.C = ctl::Matrix::Identity(n, n);
              c.D = ctl::Matrix::Zero(n, B.cols());
              const ctl::StateSpace dz = ctl::c2d(c, Ts, ctl::Discretization::zoh);
              lr = ctl::dlqr(dz.A, dz.B, Q, R);
            }
            res["K"] = to_json(lr.K);
            res["S"] = to_json(lr.S);
            res["closed_loop_poles"] = to_json(sorted(lr.closed_loop_poles));
          }
        } else if (method == "place") {
          std::optional<ctl::ComplexVector> poles;
          if (const json* p = d.get("poles")) poles = read_poles(*p, d.child("poles"), issues);
          else issues.add(d.child("poles"), nullptr, "is required: " + std::to_string(n) + " poles, each a number or [re, im]");
          d.finish();
          if (poles && issues.size() == before) {
            const ctl::PlaceResult pr = ctl::place(A, B, *poles);
            res["K"] = to_json(pr.K);
            res["closed_loop_poles"] = to_json(sorted(pr.closed_loop_poles));
          }
        } else if (method == "observer" || method == "reduced-observer") {
          std::optional<ctl::ComplexVector> poles;
          if (const json* p = d.get("poles")) poles = read_poles(*p, d.child("poles"), issues);
          else issues.add(d.child("poles"), nullptr, "is required: the observer poles, each a number or [re, im]");
          d.finish();
          if (poles && issues.size() == before) {
            if (method == "observer") {
              const ctl::ObserverResult o = ctl::observer_gain(sys.A, sys.C, *poles);
              res["L"] = to_json(o.L);
              res["observer_poles"] = to_json(sorted(o.observer_poles));
            } else {
              const ctl::ReducedObserverResult o = ctl::reduced_order_observer(sys.A, sys.B, 1, *poles);
              res["measured_states"] = json::array({state_names.front()});
              res["L"] = to_json(o.L);
              res["M"] = to_json(o.M);
              res["N"] = to_json(o.N);
              res["P"] = to_json(o.P);
              res["observer_poles"] = to_json(sorted(o.observer_poles));
            }
          }
        } else {
          d.finish();
        }
      } catch (const ctl::DesignError& e) {
        json v = (*designs)[i];
        issues.add(path, &v, std::string("no solution: ") + e.what());
      }
      results.push_back(res);
    }
  }
  issues.throw_if_any();
  out["designs"] = results;
  return out;
}

}  // namespace maglev::config
