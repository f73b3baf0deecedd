// design_summary(): what the design preview shows of a parsed controller (design.h).
#include "maglev/config/design.h"
#include "maglev/config/experiment.h"

#include "maglev/control/lqr_integral_observer.h"
#include "maglev/control/state_feedback.h"

#include <cmath>

namespace maglev::config {
namespace {

using nlohmann::json;

json poles_json(const control::ComplexVector& p) {
  json out = json::array();
  for (Eigen::Index i = 0; i < p.size(); ++i) out.push_back({p[i].real(), p[i].imag()});
  return out;
}

json row_json(const control::Matrix& gains) {
  json out = json::array();
  for (Eigen::Index i = 0; i < gains.size(); ++i) out.push_back(gains.data()[i]);
  return out;
}

// The roots of s² + b s + c0, as [re, im] pairs.
json quadratic_roots(double b, double c0) {
  const double disc = b * b - 4.0 * c0;
  json out = json::array();
  if (disc >= 0) {
    out.push_back({(-b - std::sqrt(disc)) / 2.0, 0.0});
    out.push_back({(-b + std::sqrt(disc)) / 2.0, 0.0});
  } else {
    out.push_back({-b / 2.0, std::sqrt(-disc) / 2.0});
    out.push_back({-b / 2.0, -std::sqrt(-disc) / 2.0});
  }
  return out;
}

}  // namespace

json design_summary(const Experiment& ex) {
  if (auto* c = dynamic_cast<const control::LqrIntegralObserverController*>(ex.controller.get())) {
    const auto& d = c->design();
    return {{"K", row_json(d.K)}, {"closed_loop_poles", poles_json(d.closed_loop_poles)}, {"observer_gain_L", row_json(d.L)},
            {"observer_poles", poles_json(d.observer_poles)}, {"operating_gap_m", d.operating_gap_m}, {"u_eq", d.u_eq},
            {"K_order", "gap-first augmented state, integral last"}};
  }
  if (auto* f = dynamic_cast<const control::StateFeedbackController*>(ex.controller.get())) {
    const auto& d = f->design();
    return {{"K", row_json(d.K)}, {"closed_loop_poles", poles_json(d.closed_loop_poles)},
            {"operating_gap_m", d.operating_gap_m}, {"u_eq", d.u_eq}, {"K_order", "gap-first state"}};
  }
  const json& cp = ex.document["controller"]["parameters"];
  if (cp.contains("k1") && ex.controller_model->preset() == "ecp-730") {
    const double c1 = ex.controller_model->get("c1_per_s");
    const double k1 = cp["k1"], k2 = cp["k2"], h1 = cp["h1"], h2 = cp["h2"];
    return {{"K", {k1, k2}}, {"closed_loop_poles", quadratic_roots(k2, k1)},
            {"observer_poles", quadratic_roots(h1 + c1, h1 * c1 + h2)}, {"observer_gain_L", {h1, h2}},
            {"K_order", "outer loop (k1 on the gap error, k2 on the velocity) of the linearized loop"}};
  }
  return nullptr;
}

}  // namespace maglev::config
