// The controller-parameter table (controller_schema.h): the one list of every controller
// parameter's kind, unit, limits, default and presets, read by parse_controller() and published
// by the server for the page's forms.
#include "maglev/config/controller_schema.h"

#include "maglev/config/issues.h"

#include "maglev/config/experiment.h"
#include "maglev/control/lqr_integral_observer.h"
#include "maglev/control/state_feedback.h"

#include <cmath>

namespace maglev::config {

using nlohmann::json;
namespace ctl = maglev::control;

namespace {

using P = ControllerParameter;

P number(std::string name, std::string unit, json def, std::string description) {
  P p;
  p.name = std::move(name);
  p.unit = std::move(unit);
  p.default_value = std::move(def);
  p.required = p.default_value.is_null();
  p.description = std::move(description);
  return p;
}
P at_least(P p, double lo, bool exclusive) {
  p.min = lo;
  p.min_exclusive = exclusive;
  return p;
}
P positive(P p) { return at_least(std::move(p), 0.0, true); }
P non_negative(P p) { return at_least(std::move(p), 0.0, false); }
P choice(std::string name, std::vector<std::string> choices, std::string def, std::string description) {
  P p;
  p.name = std::move(name);
  p.kind = "choice";
  p.choices = std::move(choices);
  p.default_value = std::move(def);
  p.description = std::move(description);
  return p;
}
P of_design(P p, std::string design, bool required) {
  p.design = std::move(design);
  p.required = required;
  return p;
}

std::string input_unit(const ctl::NominalModel& m) { return m.input_unit() == "1" ? "" : m.input_unit(); }

void add_output_limits(std::vector<P>& ps, const ctl::NominalModel& m) {
  P lo = number("output_min", input_unit(m), m.input_min(),
                "lowest command; within the actuator's range, below output_max");
  lo.min = m.input_min();
  lo.max = m.input_max();
  lo.below = "output_max";
  P hi = number("output_max", input_unit(m), m.input_max(), "highest command; within the actuator's range");
  hi.min = m.input_min();
  hi.max = m.input_max();
  ps.push_back(lo);
  ps.push_back(hi);
}

P error_unit() {
  return choice("error_unit", {"m", "cm", "mm"}, "m", "unit the error is measured in before the gains act (the seed 000 gains are per cm)");
}

P operating_gap(const ctl::NominalModel& m) {
  P p = number("operating_gap_m", "m", m.operating_gap_m(), "gap the model is linearized at; within the travel");
  p.min = m.gap_min_m();
  p.max = m.gap_max_m();
  return p;
}

// K, poles or Q and R: the three ways to the gain of a designed law on a state of size n.
void add_gain_designs(std::vector<P>& ps, size_t n, const std::string& what) {
  P k;
  k.name = "K";
  k.kind = "vector";
  k.length = n;
  k.required = true;
  k.design = "gains";
  k.description = "the gain itself, on the " + what + " (u = u_eq - K x)";
  P poles;
  poles.name = "poles";
  poles.kind = "poles";
  poles.length = n;
  poles.required = true;
  poles.design = "place";
  poles.unit = "rad/s";
  poles.description = "closed-loop poles the gain places (pole placement), each a number or [re, im]; complex ones in conjugate pairs";
  P q;
  q.name = "Q";
  q.kind = "matrix";
  q.length = n;
  q.min = 0.0;
  q.required = true;
  q.design = "lqr";
  q.description = "LQR state weights on the " + what + ": " + std::to_string(n) + " diagonal weights >= 0 or an " +
                  std::to_string(n) + "x" + std::to_string(n) + " matrix";
  ps.push_back(q);
  ps.push_back(of_design(positive(number("R", "", 1.0, "LQR input weight")), "lqr", false));
  ps.push_back(poles);
  ps.push_back(k);
}

}  // namespace

std::vector<ControllerType> controller_types(const ctl::NominalModel& m) {
  const std::vector<std::string> all(ctl::preset_names().begin(), ctl::preset_names().end());
  const std::string iu = input_unit(m);
  const auto n = static_cast<size_t>(m.states());
  std::vector<ControllerType> out;

  for (const std::string t : {"pd", "pid"}) {
    ControllerType c{t, t == "pd" ? "PD" : "PID",
                     "u = offset + Kp (e + I + Td D), e = s (r - y) in error_unit" , all, {}, {}};
    if (t == "pd") c.description = "u = offset + Kp (e + Td de/dt), e = s (r - y) in error_unit";
    auto& ps = c.parameters;
    ps.push_back(number("Kp", "", nullptr, "proportional gain (input unit per error_unit)"));
    ps.push_back(non_negative(number("Td_s", "s", 0.0, "derivative time")));
    if (t == "pid") ps.push_back(positive(number("Ti_s", "s", nullptr, "integral time")));
    ps.push_back(number("offset", iu, 0.0, "command added to the law's output"));
    ps.push_back(error_unit());
    ps.push_back(choice("derivative_on", {"error", "measurement"}, "error", "what the derivative acts on"));
    ps.push_back(non_negative(number("derivative_filter_s", "s", 0.0, "time constant of the derivative's first-order filter (0: raw difference)")));
    if (t == "pid") {
      ps.push_back(choice("anti_windup", {"clamping", "back-calculation", "none"}, "clamping", "integrator anti-windup"));
      ps.push_back(non_negative(number("tracking_time_s", "s", 0.0, "back-calculation tracking time (0: Ti_s)")));
    }
    add_output_limits(ps, m);
    out.push_back(std::move(c));
  }

  for (const std::string t : {"feedback-linearization", "fl-pi", "fl-switched"}) {
    ControllerType c{t, t == "feedback-linearization" ? "Feedback linearization + observer"
                        : t == "fl-pi"                ? "Feedback linearization + PI"
                                                      : "Feedback linearization, switched PI / lead-lag",
                     "seed 001's laws on the repulsive rig's force law (eq. 9-19)", {"ecp-730"}, {}, {}};
    auto& ps = c.parameters;
    ps.push_back(positive(number("k1", "1/s^2", 1344.0, "outer-loop gain on the gap error")));
    ps.push_back(positive(number("k2", "1/s", 100.0, "outer-loop gain on the velocity")));
    ps.push_back(positive(number("h1", "1/s", 190.0, "observer gain on the gap")));
    ps.push_back(positive(number("h2", "1/s^2", 8360.0, "observer gain on the velocity")));
    if (t != "feedback-linearization") {
      ps.push_back(non_negative(number("kp", "", 9.751, "PI proportional gain (eq. 17)")));
      ps.push_back(non_negative(number("ki", "1/s", 59.96, "PI integral gain (eq. 17)")));
    }
    if (t == "fl-switched") {
      ps.push_back(positive(number("lead_gain", "", 18.8286, "lead-lag gain (eq. 19)")));
      ps.push_back(positive(number("lead_zero_rad_s", "rad/s", 50.55, "lead-lag zero")));
      ps.push_back(positive(number("lead_pole_rad_s", "rad/s", 100.0, "lead-lag pole")));
      ps.push_back(positive(number("e_band_m", "m", 4e-4, "switching region: |e| at most this")));
      ps.push_back(positive(number("de_band_m_per_s", "m/s", 1e-3, "switching region: |de/dt| at most this")));
    }
    add_output_limits(ps, m);
    out.push_back(std::move(c));
  }

  {
    ControllerType c{"lqr-integral-observer", "LQR + integral + reduced-order observer",
                     "u = u_eq - K (xi_hat, x_i) on the linearization, integral of r - y, unmeasured states from a reduced-order observer (CORi of seed 002)",
                     all, {"lqr", "place", "gains"}, {}};
    auto& ps = c.parameters;
    add_gain_designs(ps, n + 1, "gap-first state augmented with the integral (last)");
    P op;
    op.name = "observer_poles";
    op.kind = "poles";
    op.length = n - 1;
    op.required = true;
    op.unit = "rad/s";
    op.description = "poles of the reduced-order observer (one per unmeasured state), each a number or [re, im]";
    ps.push_back(op);
    ps.push_back(operating_gap(m));
    add_output_limits(ps, m);
    out.push_back(std::move(c));
  }
  {
    ControllerType c{"state-feedback", "State feedback (LQR or pole placement)",
                     "u = u_r - K (x - x_r) on the measured gap and current, velocity filtered from the gap (CREM of seed 002)",
                     all, {"lqr", "place", "gains"}, {}};
    auto& ps = c.parameters;
    add_gain_designs(ps, n, "gap-first state");
    ps.push_back(non_negative(number("velocity_filter_tau_s", "s", 0.004, "time constant of the velocity filter s/(tau s + 1)")));
    ps.push_back(choice("reference_form", {"equilibrium", "error"}, "equilibrium", "how the reference enters (docs/controllers.md)"));
    ps.push_back(operating_gap(m));
    add_output_limits(ps, m);
    out.push_back(std::move(c));
  }
  for (const std::string t : {"transfer-function", "state-space"}) {
    ControllerType c{t, t == "transfer-function" ? "Transfer function" : "State space",
                     "a linear controller designed elsewhere, acting on w = s (r - y)", all, {}, {}};
    auto& ps = c.parameters;
    if (t == "transfer-function") {
      P num;
      num.name = "num";
      num.kind = "vector";
      num.required = true;
      num.description = "numerator coefficients, descending powers (proper: degree at most den's)";
      P den = num;
      den.name = "den";
      den.description = "denominator coefficients, descending powers";
      ps.push_back(num);
      ps.push_back(den);
      ps.push_back(choice("input", {"error"}, "error", "the controller's input"));
    } else {
      for (const char* k : {"A", "B", "C", "D"}) {
        P mat;
        mat.name = k;
        mat.kind = "matrix";
        mat.required = std::string(k) != "D";
        mat.description = std::string(k) == "D" ? "feedthrough, 1 x inputs (default zero)" : std::string("matrix ") + k + " (array of rows)";
        ps.push_back(mat);
      }
      ps.push_back(choice("input", {"error", "reference-and-measurement"}, "error", "one input w = s (r - y), or two, (s r, s y)"));
    }
    ps.push_back(choice("domain", {"continuous", "discrete"}, "continuous", "continuous (discretized at the sample time) or discrete"));
    ps.push_back(choice("discretization", {"tustin", "zoh"}, "tustin", "discretization of a continuous controller"));
    ps.push_back(number("offset", iu, 0.0, "command added to the output"));
    ps.push_back(error_unit());
    add_output_limits(ps, m);
    out.push_back(std::move(c));
  }
  {
    ControllerType c{"open-loop", "Open loop (command profile)", "the command follows a profile; the measurement is ignored (identification)", all, {}, {}};
    P prof;
    prof.name = "profile";
    prof.kind = "reference";
    prof.unit = iu;
    prof.required = true;
    prof.description = "a reference of any type with unitless fields in the input unit, e.g. {\"type\": \"constant\", \"value\": 0.3}";
    c.parameters.push_back(prof);
    add_output_limits(c.parameters, m);
    out.push_back(std::move(c));
  }
  return out;
}

const ControllerType* find_controller_type(const std::vector<ControllerType>& types, const std::string& type) {
  for (const auto& t : types)
    if (t.type == type) return &t;
  return nullptr;
}

json suggested_parameters(const std::string& type, const ctl::NominalModel& model) {
  const std::string preset = model.preset();
  // A PD (cauca-lowcost: Table 4) as gains, and the same PD with a derivative filter tau as
  // a transfer function Kp((tau + Td)s + 1)/(tau s + 1) and as its state-space realization.
  struct Pd {
    double Kp, Td, tau, offset;
    const char* unit;
    double Ti;
  };
  Pd pd{};
  if (preset == "cauca-lowcost") pd = {-0.643, 0.079, 5e-4, 0.295, "cm", 1.0};
  else if (preset == "ecp-730") pd = {60.0, 0.0845, 0.005, 1.582, "m", 0.5};
  else if (preset == "quanser-maglev") pd = {-1440.0, 0.0534, 0.002, 10.95, "m", 2.0};
  else return json::object();
  auto r6 = [](double v) { return std::round(v * 1e6) / 1e6; };
  if (type == "pd" || type == "pid") {
    json p = {{"Kp", pd.Kp}, {"Td_s", pd.Td}, {"offset", pd.offset}, {"error_unit", pd.unit}};
    if (preset == "ecp-730") p["derivative_filter_s"] = 0.005;   // the 80 µm quantization
    if (type == "pid") p["Ti_s"] = pd.Ti;
    return p;
  }
  if (type == "transfer-function")
    return {{"num", {r6(pd.Kp * (pd.tau + pd.Td)), pd.Kp}}, {"den", {pd.tau, 1.0}}, {"offset", pd.offset}, {"error_unit", pd.unit}};
  if (type == "state-space") {
    const double D = pd.Kp * (pd.tau + pd.Td) / pd.tau;
    return {{"A", {{-1.0 / pd.tau}}}, {"B", {{1.0}}}, {"C", {{r6((pd.Kp - D) / pd.tau)}}}, {"D", {{r6(D)}}},
            {"offset", pd.offset}, {"error_unit", pd.unit}};
  }
  if (type == "open-loop") {
    double u = 0.0;
    try {
      u = model.equilibrium(model.operating_gap_m()).u;
    } catch (const ctl::ParameterError&) {
      u = 0.5 * (model.input_min() + model.input_max());
    }
    return {{"profile", {{"type", "constant"}, {"value", r6(u)}}}};
  }
  if (type == "lqr-integral-observer" || type == "state-feedback") {
    const bool integral = type == "lqr-integral-observer";
    json p;
    if (preset == "cauca-lowcost") {
      p = integral ? json{{"Q", {1e5, 1.0, 1.0, 1e5}}, {"poles", {-80.0, {-60.0, 40.0}, {-60.0, -40.0}, -5.0}},
                          {"observer_poles", {{-160.0, 100.0}, {-160.0, -100.0}}}}
                   : json{{"Q", {1e4, 1.0, 1.0}}, {"poles", {-80.0, {-60.0, 40.0}, {-60.0, -40.0}}}};
    } else if (preset == "ecp-730") {
      p = integral ? json{{"Q", {1e4, 1.0, 1e4}}, {"poles", {{-20.0, 20.0}, {-20.0, -20.0}, -5.0}}, {"observer_poles", {-100.0}}}
                   : json{{"Q", {1e4, 1.0}}, {"poles", {{-20.0, 20.0}, {-20.0, -20.0}}}};
    } else {
      p = integral ? json{{"Q", {100.0, 1.0, 1.0, 1000.0}}, {"poles", {-60.0, {-40.0, 30.0}, {-40.0, -30.0}, -5.0}},
                          {"observer_poles", {{-160.0, 100.0}, {-160.0, -100.0}}}}
                   : json{{"Q", {1000.0, 1.0, 1.0}}, {"poles", {-60.0, {-40.0, 30.0}, {-40.0, -30.0}}}};
    }
    p["R"] = 1.0;
    // "gains": the gain of the suggested LQR design.
    try {
      json c = {{"type", type}, {"parameters", {{"Q", p["Q"]}, {"R", 1.0}}}};
      if (integral) c["parameters"]["observer_poles"] = p["observer_poles"];
      auto law = parse_controller(c, model, model.default_sample_time_s(), nullptr);
      const ctl::Matrix K = integral ? dynamic_cast<ctl::LqrIntegralObserverController&>(*law).design().K
                                     : dynamic_cast<ctl::StateFeedbackController&>(*law).design().K;
      json k = json::array();
      for (Eigen::Index i = 0; i < K.size(); ++i) k.push_back(r6(K.data()[i]));
      p["K"] = k;
    } catch (const std::exception&) {
    }
    return p;
  }
  return json::object();
}

json controller_schema(const ctl::NominalModel& model) {
  json out = json::array();
  for (const auto& t : controller_types(model)) {
    json params = json::array();
    for (const auto& p : t.parameters) {
      json j = {{"name", p.name}, {"kind", p.kind}, {"required", p.required}, {"description", p.description}};
      if (!p.unit.empty()) j["unit"] = p.unit;
      if (p.min) j["min"] = *p.min;
      if (p.max) j["max"] = *p.max;
      if (p.min && p.min_exclusive) j["min_exclusive"] = true;
      if (p.max && p.max_exclusive) j["max_exclusive"] = true;
      if (!p.choices.empty()) j["choices"] = p.choices;
      if (p.length) j["length"] = *p.length;
      if (!p.default_value.is_null()) j["default"] = p.default_value;
      if (!p.design.empty()) j["design"] = p.design;
      if (!p.below.empty()) j["below"] = p.below;
      params.push_back(j);
    }
    bool valid = false;
    for (const auto& pr : t.presets) valid = valid || pr == model.preset();
    json j = {{"type", t.type}, {"label", t.label}, {"description", t.description}, {"presets", t.presets},
              {"valid", valid}, {"designs", t.designs}, {"parameters", params}};
    j["suggested"] = valid ? suggested_parameters(t.type, model) : json::object();
    out.push_back(j);
  }
  return out;
}

}  // namespace maglev::config
