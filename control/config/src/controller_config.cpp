// The controller part of an experiment document → control::Controller, and the papers'
// named designs ("from_paper" shortcuts).
#include "json_reader.h"

#include "maglev/config/experiment.h"
#include "maglev/control/feedback_linearization.h"
#include "maglev/control/linear_controller.h"
#include "maglev/control/lqr_integral_observer.h"
#include "maglev/control/open_loop.h"
#include "maglev/control/pid_controller.h"
#include "maglev/control/state_feedback.h"

namespace maglev::config {

using namespace detail;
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
    return json::array({
        {{"type", "lqr-integral-observer"}, {"name", "cori"}, {"source", "seed 002, CORi (Table II)"},
         {"parameters", {{"Q", {100.0, 1.0, 1.0, 1000.0}}, {"R", 1.0},
                         {"observer_poles", {{-160.0, 100.0}, {-160.0, -100.0}}}}}},
        {{"type", "state-feedback"}, {"name", "crem"}, {"source", "seed 002, CREM baseline"},
         {"parameters", {{"Q", {1000.0, 1.0, 1.0}}, {"R", 1.0}, {"velocity_filter_tau_s", 0.004},
                         {"reference_form", "equilibrium"}}}}});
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

// output_min/output_max, defaulting to the actuator range and refused outside it.
Limits read_limits(ObjectReader& r, const ctl::NominalModel& model, json& out, Issues& issues) {
  const Range range = between(model.input_min(), model.input_max());
  const double lo = r.number("output_min", model.input_min(), range);
  const double hi = r.number("output_max", model.input_max(), range);
  if (!std::isnan(lo) && !std::isnan(hi) && !(lo < hi))
    issues.add(r.child("output_min"), &out, "must be below output_max (" + num_text(hi) + ")");
  out["output_min"] = lo;
  out["output_max"] = hi;
  return {lo, hi};
}

// Q as n diagonal weights or an n×n matrix.
void read_weights(ObjectReader& r, const std::string& key, Eigen::Index n, ctl::Vector& diag,
                  ctl::Matrix& full, json& out, Issues& issues) {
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
    auto v = read_vector(*q, r.child(key), issues, static_cast<size_t>(n), non_negative());
    if (v) diag = *v;
  }
  out[key] = *q;
}

void require_preset(const std::string& type, const ctl::NominalModel& model, const std::string& want,
                    const std::string& path, Issues& issues) {
  if (model.preset() != want) {
    json t = type;
    issues.add(path + ".type", &t, "is designed for preset " + want + " (its force law); this experiment's preset is " +
                                       model.preset());
  }
}

}  // namespace

std::unique_ptr<ctl::Controller> parse_controller(const json& controller, const ctl::NominalModel& model,
                                                  double Ts, json* expanded, const std::string& path) {
  Issues issues;
  ObjectReader top(controller, path, issues);
  if (!top.ok()) issues.throw_if_any();
  static const std::vector<std::string> types{"pd", "pid", "feedback-linearization", "fl-pi", "fl-switched",
                                              "lqr-integral-observer", "state-feedback", "transfer-function",
                                              "state-space", "open-loop"};
  const std::string type = top.choice("type", types, std::nullopt);
  top.get("model");   // read by parse_experiment (the controller's model overrides)

  // Parameters: the paper's named design (if any) overlaid with what the document gives.
  json params = json::object();
  std::string from_paper;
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
          from_paper = fp->get<std::string>();
          found = true;
        }
    if (!found)
      issues.add(top.child("from_paper"), fp,
                 names.empty() ? "preset " + model.preset() + " has no paper design of type " + type
                               : "must be one of " + join(names) + " for a " + type + " on " + model.preset());
  }
  const std::string ppath = top.child("parameters");
  if (const json* given = top.get("parameters")) {
    if (!given->is_object()) issues.add(ppath, given, "must be a JSON object");
    else for (auto it = given->begin(); it != given->end(); ++it) params[it.key()] = it.value();
  }
  top.finish();
  if (type.empty()) issues.throw_if_any();

  json out = json::object();
  ObjectReader r(params, ppath, issues);
  std::unique_ptr<ctl::Controller> result;
  auto num = [&](const std::string& key, std::optional<double> fallback, Range range = any()) {
    const double v = r.number(key, fallback, range);
    out[key] = v;
    return v;
  };
  auto build = [&](auto&& make) {
    if (!issues.empty()) return;
    try {
      result = make();
    } catch (const ctl::ParameterError& e) {
      issues.add(ppath, &params, e.what());
    } catch (const ctl::DesignError& e) {
      issues.add(ppath, &params, std::string("no design: ") + e.what());
    }
  };

  if (type == "pd" || type == "pid") {
    ctl::PidParams p;
    p.sample_time_s = Ts;
    p.Kp = num("Kp", std::nullopt);
    p.Td_s = num("Td_s", 0.0, non_negative());
    if (type == "pid") p.Ti_s = num("Ti_s", std::nullopt, positive());
    p.offset = num("offset", 0.0);
    const std::string unit = r.choice("error_unit", {"m", "cm", "mm"}, "m");
    out["error_unit"] = unit;
    p.error_scale = error_scale(unit);
    const std::string don = r.choice("derivative_on", {"error", "measurement"}, "error");
    out["derivative_on"] = don;
    p.derivative_on = don == "measurement" ? ctl::DerivativeOn::measurement : ctl::DerivativeOn::error;
    p.derivative_filter_s = num("derivative_filter_s", 0.0, non_negative());
    if (type == "pid") {
      const std::string aw = r.choice("anti_windup", {"clamping", "back-calculation", "none"}, "clamping");
      out["anti_windup"] = aw;
      p.anti_windup = aw == "none" ? ctl::AntiWindup::none
                      : aw == "back-calculation" ? ctl::AntiWindup::back_calculation
                                                 : ctl::AntiWindup::clamping;
      p.tracking_time_s = num("tracking_time_s", 0.0, non_negative());
    }
    const Limits l = read_limits(r, model, out, issues);
    p.output_min = l.min;
    p.output_max = l.max;
    build([&] { return std::make_unique<ctl::PidController>(p, type); });
  } else if (type == "feedback-linearization" || type == "fl-pi" || type == "fl-switched") {
    require_preset(type, model, "ecp-730", path, issues);
    ctl::FeedbackLinearizationParams p;
    p.sample_time_s = Ts;
    if (model.preset() == "ecp-730") {
      p.mass_kg = model.get("mass_kg");
      p.gravity_m_s2 = model.get("gravity_m_s2");
      p.a_m = model.get("a_m");
      p.b_V_N_m4 = model.get("b_V_N_m4");
      p.c1_per_s = model.get("c1_per_s");
    }
    p.k1 = num("k1", 1344.0, positive());
    p.k2 = num("k2", 100.0, positive());
    p.h1 = num("h1", 190.0, positive());
    p.h2 = num("h2", 8360.0, positive());
    ctl::FlMode mode = ctl::FlMode::fl;
    if (type != "feedback-linearization") {
      mode = type == "fl-pi" ? ctl::FlMode::fl_pi : ctl::FlMode::fl_switched;
      p.kp = num("kp", 9.751, non_negative());
      p.ki = num("ki", 59.96, non_negative());
    }
    if (type == "fl-switched") {
      p.lead_gain = num("lead_gain", 18.8286, positive());
      p.lead_zero_rad_s = num("lead_zero_rad_s", 50.55, positive());
      p.lead_pole_rad_s = num("lead_pole_rad_s", 100.0, positive());
      p.e_band_m = num("e_band_m", 4e-4, positive());
      p.de_band_m_per_s = num("de_band_m_per_s", 1e-3, positive());
    }
    const Limits l = read_limits(r, model, out, issues);
    p.output_min = l.min;
    p.output_max = l.max;
    build([&] { return std::make_unique<ctl::FeedbackLinearizationController>(p, mode); });
  } else if (type == "lqr-integral-observer") {
    ctl::LqrIntegralObserverParams p;
    p.sample_time_s = Ts;
    const Eigen::Index n = model.states();
    p.operating_gap_m = num("operating_gap_m", model.operating_gap_m(), between(model.gap_min_m(), model.gap_max_m()));
    if (const json* k = r.get("K")) {
      auto K = read_vector(*k, r.child("K"), issues, static_cast<size_t>(n + 1));
      if (K) p.K = ctl::Matrix(K->transpose());
      out["K"] = *k;
    } else {
      read_weights(r, "Q", n + 1, p.Q, p.Q_full, out, issues);
      p.R = num("R", 1.0, positive());
    }
    if (const json* op = r.get("observer_poles")) {
      auto poles = read_poles(*op, r.child("observer_poles"), issues);
      if (poles && poles->size() != n - 1)
        issues.add(r.child("observer_poles"), op, "must have " + std::to_string(n - 1) +
                                                      " poles (one per unmeasured state of " + model.preset() + ")");
      else if (poles) p.observer_poles = *poles;
      out["observer_poles"] = *op;
    } else {
      issues.add(r.child("observer_poles"), nullptr, "is required: " + std::to_string(n - 1) + " poles, each a number or [re, im]");
    }
    const Limits l = read_limits(r, model, out, issues);
    p.output_min = l.min;
    p.output_max = l.max;
    build([&] { return std::make_unique<ctl::LqrIntegralObserverController>(model, p); });
  } else if (type == "state-feedback") {
    ctl::StateFeedbackParams p;
    p.sample_time_s = Ts;
    const Eigen::Index n = model.states();
    p.operating_gap_m = num("operating_gap_m", model.operating_gap_m(), between(model.gap_min_m(), model.gap_max_m()));
    if (const json* k = r.get("K")) {
      auto K = read_vector(*k, r.child("K"), issues, static_cast<size_t>(n));
      if (K) p.K = ctl::Matrix(K->transpose());
      out["K"] = *k;
    } else {
      read_weights(r, "Q", n, p.Q, p.Q_full, out, issues);
      p.R = num("R", 1.0, positive());
    }
    p.velocity_filter_tau_s = num("velocity_filter_tau_s", 0.004, non_negative());
    const std::string form = r.choice("reference_form", {"equilibrium", "error"}, "equilibrium");
    out["reference_form"] = form;
    p.reference_form = form == "error" ? ctl::ReferenceForm::error : ctl::ReferenceForm::equilibrium;
    const Limits l = read_limits(r, model, out, issues);
    p.output_min = l.min;
    p.output_max = l.max;
    build([&] { return std::make_unique<ctl::StateFeedbackController>(model, p); });
  } else if (type == "transfer-function" || type == "state-space") {
    ctl::LinearControllerParams p;
    p.sample_time_s = Ts;
    p.offset = num("offset", 0.0);
    const std::string unit = r.choice("error_unit", {"m", "cm", "mm"}, "m");
    out["error_unit"] = unit;
    p.error_scale = error_scale(unit);
    const std::string domain = r.choice("domain", {"continuous", "discrete"}, "continuous");
    out["domain"] = domain;
    const std::string method = r.choice("discretization", {"tustin", "zoh"}, "tustin");
    out["discretization"] = method;
    p.method = method == "zoh" ? ctl::Discretization::zoh : ctl::Discretization::tustin;
    const double dt = domain == "discrete" ? Ts : 0.0;
    if (type == "transfer-function") {
      ctl::TransferFunction tf;
      tf.dt = dt;
      bool good = true;
      for (const char* key : {"num", "den"}) {
        const json* v = r.get(key);
        if (!v) {
          issues.add(r.child(key), nullptr, "is required: coefficients in descending powers");
          good = false;
          continue;
        }
        auto c = read_vector(*v, r.child(key), issues);
        if (!c || c->size() == 0) {
          if (c) issues.add(r.child(key), v, "must have at least one coefficient");
          good = false;
          continue;
        }
        (std::string(key) == "num" ? tf.num : tf.den) = *c;
        out[key] = *v;
      }
      if (good) {
        // Strip leading zeros before judging properness.
        auto degree = [](const ctl::Vector& c) {
          Eigen::Index k = 0;
          while (k < c.size() && c(k) == 0.0) ++k;
          return k == c.size() ? Eigen::Index(-1) : c.size() - 1 - k;
        };
        const auto dn = degree(tf.num), dd = degree(tf.den);
        if (dd < 0) issues.add(r.child("den"), &params["den"], "must not be all zeros");
        else if (dn > dd)
          issues.add(r.child("num"), &params["num"],
                     "improper transfer function: numerator degree " + std::to_string(dn) +
                         " exceeds denominator degree " + std::to_string(dd) + " (a controller must be proper)");
        else {
          tf.den = tf.den.tail(dd + 1).eval();
          if (dn >= 0) tf.num = tf.num.tail(dn + 1).eval();
          else tf.num = ctl::Vector::Zero(1);
        }
      }
      const std::string input = r.choice("input", {"error"}, "error");
      out["input"] = input;
      const Limits l = read_limits(r, model, out, issues);
      p.output_min = l.min;
      p.output_max = l.max;
      build([&] { return std::make_unique<ctl::LinearController>(tf, p); });
    } else {
      const std::string input = r.choice("input", {"error", "reference-and-measurement"}, "error");
      out["input"] = input;
      p.input = input == "error" ? ctl::LinearInput::error : ctl::LinearInput::reference_and_measurement;
      const Eigen::Index m = input == "error" ? 1 : 2;
      ctl::StateSpace sys;
      sys.dt = dt;
      std::optional<ctl::Matrix> mats[4];
      const char* keys[4] = {"A", "B", "C", "D"};
      for (int k = 0; k < 4; ++k) {
        const json* v = r.get(keys[k]);
        if (!v) {
          if (k == 3) continue;   // D defaults to zero
          issues.add(r.child(keys[k]), nullptr, "is required: a matrix (array of rows)");
          continue;
        }
        mats[k] = read_matrix(*v, r.child(keys[k]), issues);
        out[keys[k]] = *v;
      }
      if (mats[0] && mats[1] && mats[2]) {
        const auto n = mats[0]->rows();
        if (mats[0]->cols() != n)
          issues.add(r.child("A"), &params["A"], "must be square, got " + std::to_string(n) + "x" + std::to_string(mats[0]->cols()));
        if (mats[1]->rows() != n || mats[1]->cols() != m)
          issues.add(r.child("B"), &params["B"], "must be " + std::to_string(n) + "x" + std::to_string(m) + " (A is " +
                                                     std::to_string(n) + "x" + std::to_string(n) + ", input " + input + "), got " +
                                                     std::to_string(mats[1]->rows()) + "x" + std::to_string(mats[1]->cols()));
        if (mats[2]->rows() != 1 || mats[2]->cols() != n)
          issues.add(r.child("C"), &params["C"], "must be 1x" + std::to_string(n) + ", got " +
                                                     std::to_string(mats[2]->rows()) + "x" + std::to_string(mats[2]->cols()));
        if (!mats[3]) {
          mats[3] = ctl::Matrix::Zero(1, m);
          out["D"] = to_json(*mats[3]);
        } else if (mats[3]->rows() != 1 || mats[3]->cols() != m)
          issues.add(r.child("D"), &params["D"], "must be 1x" + std::to_string(m) + ", got " +
                                                     std::to_string(mats[3]->rows()) + "x" + std::to_string(mats[3]->cols()));
        sys.A = *mats[0];
        sys.B = *mats[1];
        sys.C = *mats[2];
        sys.D = *mats[3];
      }
      const Limits l = read_limits(r, model, out, issues);
      p.output_min = l.min;
      p.output_max = l.max;
      build([&] { return std::make_unique<ctl::LinearController>(sys, p); });
    }
  } else if (type == "open-loop") {
    const json* prof = r.get("profile");
    std::unique_ptr<ctl::Reference> profile;
    if (!prof) {
      issues.add(r.child("profile"), nullptr, "is required: a command profile, any reference type with unitless fields (e.g. {\"type\": \"constant\", \"value\": 0.3})");
    } else {
      try {
        json pe;
        profile = parse_reference(*prof, 0.0, &pe, r.child("profile"), "");
        out["profile"] = pe;
      } catch (const ConfigError& e) {
        for (const auto& i : e.issues()) issues.list().push_back(i);
      }
    }
    const Limits l = read_limits(r, model, out, issues);
    build([&] { return std::make_unique<ctl::OpenLoopController>(std::move(profile), Ts, l.min, l.max); });
  }
  r.finish();
  issues.throw_if_any();
  if (expanded) {
    json e = {{"type", type}, {"parameters", out}};
    if (!from_paper.empty()) e["from_paper"] = from_paper;
    if (controller.contains("model")) e["model"] = controller["model"];
    *expanded = e;
  }
  return result;
}

}  // namespace maglev::config
