// The design views (design_views.h) against known answers:
//  - ecp-730's feedback-linearized loop is exactly L(s) = (k2 s + k1)/s²: its phase margin is
//    atan(k2 ωc / k1) at ωc² = (k2² + √(k2⁴ + 4 k1²))/2, it has no gain margin, its closed
//    loop's poles are the roots of s² + k2 s + k1 (so the locus over k1 is known in closed form),
//    and on the zero-order-hold double integrator the discrete poles are the roots of
//    z² − (2 − k1 T²/2 − k2 T) z + (1 − k2 T + k1 T²/2);
//  - a PD's loop gain equals C(jω)·P(jω) evaluated here from the model's own Jacobians, and
//    the same PD entered as a transfer function and as a state-space system gives the same loop;
//  - the designed laws' closed-loop poles are their designs' eig(A − B K);
//  - a locus over Kp equals the loop-gain locus scaled by Kp (two code paths);
//  - refusals name the field.
#include "maglev/config/design_views.h"
#include "maglev/config/experiment.h"
#include "maglev/control/lqr_integral_observer.h"
#include "maglev/control/nominal_model.h"
#include "maglev/control/state_feedback.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <vector>

using maglev::config::ConfigError;
using maglev::config::design_views;
using maglev::config::json;
using maglev::config::parse_experiment;

namespace {

json experiment(const std::string& preset, const json& controller, const json& reference, double duration = 2.0) {
  return {{"plant", {{"preset", preset}}}, {"controller", controller}, {"reference", reference},
          {"sample_time_s", 0.001}, {"duration_s", duration}};
}

json views(const json& doc, const json& options = json::object()) {
  const auto ex = parse_experiment(doc);
  return design_views(ex, options);
}

std::vector<std::complex<double>> complexes(const json& a) {
  std::vector<std::complex<double>> out;
  for (const auto& p : a) out.emplace_back(p[0].get<double>(), p[1].get<double>());
  std::sort(out.begin(), out.end(), [](auto x, auto y) { return x.real() != y.real() ? x.real() < y.real() : x.imag() < y.imag(); });
  return out;
}

std::vector<std::complex<double>> quadratic(double b, double c) {
  const std::complex<double> d = std::sqrt(std::complex<double>(b * b - 4 * c, 0.0));
  std::vector<std::complex<double>> out{(-b - d) / 2.0, (-b + d) / 2.0};
  std::sort(out.begin(), out.end(), [](auto x, auto y) { return x.real() != y.real() ? x.real() < y.real() : x.imag() < y.imag(); });
  return out;
}

void expect_same(const std::vector<std::complex<double>>& a, const std::vector<std::complex<double>>& b, double tol) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_LT(std::abs(a[i] - b[i]), tol * std::max(1.0, std::abs(b[i]))) << a[i] << " vs " << b[i];
}

std::string refusal(const json& doc, const json& options) {
  try {
    views(doc, options);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

const json kFl = {{"type", "feedback-linearization"}, {"parameters", {{"k1", 1344.0}, {"k2", 100.0}}}};
const json kStep = {{"type", "steps"}, {"initial_m", 0.02}, {"steps", {{{"time_s", 0.5}, {"value_m", 0.021}}}}};

}  // namespace

TEST(DesignViews, TheFeedbackLinearizedLoopIsK2sPlusK1OverSSquared) {
  const double k1 = 1344.0, k2 = 100.0, T = 0.001;
  const json v = views(experiment("ecp-730", kFl, kStep));
  const json& L = v["loop"]["continuous"];
  ASSERT_EQ(L["num"].size(), 2u);
  EXPECT_DOUBLE_EQ(L["num"][0].get<double>(), k2);
  EXPECT_DOUBLE_EQ(L["num"][1].get<double>(), k1);
  EXPECT_EQ(L["den"], json({1.0, 0.0, 0.0}));

  const double wc = std::sqrt((k2 * k2 + std::sqrt(k2 * k2 * k2 * k2 + 4 * k1 * k1)) / 2);
  const json& m = v["margins"]["continuous"];
  EXPECT_NEAR(m["gain_crossover_rad_s"].get<double>(), wc, 1e-6 * wc);
  EXPECT_NEAR(m["phase_margin_deg"].get<double>(), std::atan(k2 * wc / k1) * 180 / M_PI, 1e-6);
  EXPECT_TRUE(m["gain_margin_dB"].is_null()) << "the phase only reaches -180 deg at w = 0";

  expect_same(complexes(v["pole_zero"]["continuous"]["poles"]), quadratic(k2, k1), 1e-9);
  EXPECT_TRUE(v["pole_zero"]["continuous"]["zeros"].empty());
  // zero-order-hold double integrator closed by [k1, k2]
  expect_same(complexes(v["pole_zero"]["discrete"]["poles"]),
              quadratic(-(2 - k1 * T * T / 2 - k2 * T), 1 - k2 * T + k1 * T * T / 2), 1e-9);
  EXPECT_TRUE(v["pole_zero"]["discrete"]["stable"].get<bool>());
  EXPECT_EQ(v["pole_zero"]["observer_poles"].size(), 2u);

  // The Bode plot: |L(jw)| = |k1 + j k2 w| / w², phase -180 + atan(k2 w / k1).
  const json& b = v["bode"];
  for (size_t i = 0; i < b["omega_rad_s"].size(); i += 37) {
    const double w = b["omega_rad_s"][i];
    EXPECT_NEAR(b["continuous"]["magnitude_dB"][i].get<double>(), 20 * std::log10(std::hypot(k1, k2 * w) / (w * w)), 1e-9);
    EXPECT_NEAR(b["continuous"]["phase_deg"][i].get<double>(), -180 + std::atan(k2 * w / k1) * 180 / M_PI, 1e-7);
  }
}

TEST(DesignViews, TheLocusOverK1IsTheQuadraticsRoots) {
  const json v = views(experiment("ecp-730", kFl, kStep), {{"locus", {{"parameter", "k1"}, {"from", 100.0}, {"to", 10000.0}, {"points", 21}}}});
  const json& l = v["locus"];
  EXPECT_EQ(l["parameter"], "k1");
  EXPECT_EQ(l["skipped"], 0);
  ASSERT_EQ(l["values"].size(), 21u);
  ASSERT_EQ(l["branches"].size(), 2u);
  for (size_t k = 0; k < 21; ++k) {
    const double k1 = l["values"][k];
    expect_same(complexes(json{l["branches"][0][k], l["branches"][1][k]}), quadratic(100.0, k1), 1e-9);
  }
  // the branches are continuous: no jump between neighbouring values on either branch
  for (size_t b = 0; b < 2; ++b)
    for (size_t k = 1; k < 21; ++k) {
      const std::complex<double> p(l["branches"][b][k][0].get<double>(), l["branches"][b][k][1].get<double>());
      const std::complex<double> q(l["branches"][b][k - 1][0].get<double>(), l["branches"][b][k - 1][1].get<double>());
      EXPECT_LT(std::abs(p - q), 40.0) << "branch " << b << " at " << k;
    }
}

TEST(DesignViews, TheFlPredictionFollowsTheSecondOrderStep) {
  // T(s) = k1/(s² + k2 s + k1) with poles -16 and -84: the step is 1 - (84 e^-16t - 16 e^-84t)/68.
  const json v = views(experiment("ecp-730", kFl, kStep));
  const json& p = v["prediction"];
  EXPECT_EQ(p["starts"], "settled at the first reference");
  const size_t n = p["t_s"].size();
  ASSERT_GT(n, 1000u);
  double worst = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const double t = p["t_s"][i].get<double>() - 0.5;
    const double expected = 0.02 + (t < 0 ? 0.0 : 0.001 * (1 - (84 * std::exp(-16 * t) - 16 * std::exp(-84 * t)) / 68));
    worst = std::max(worst, std::abs(p["gap_m"][i].get<double>() - expected));
  }
  EXPECT_LT(worst, 0.03 * 0.001) << "within 3 % of the 1 mm step: the zero-order hold's sampling only";
  EXPECT_FALSE(p.contains("u")) << "the linearized loop's input is an acceleration, not the coil's";
}

TEST(DesignViews, APdsLoopIsItsGainTimesThePlantAndTheTfAndSsFormsAgree) {
  const double Kp = -0.643, Td = 0.079, tau = 5e-4, s = 100.0;
  const json pd = {{"type", "pd"}, {"parameters", {{"Kp", Kp}, {"Td_s", Td}, {"offset", 0.295}, {"error_unit", "cm"}, {"derivative_filter_s", tau}}}};
  const json ref = {{"type", "constant"}, {"value_m", 0.005}};
  const json v = views(experiment("cauca-lowcost", pd, ref));
  // P(jw) = C (jwI - A)^-1 B from the model's Jacobians
  auto model = maglev::control::make_nominal_model("cauca-lowcost");
  const auto eq = model->equilibrium(v["operating_gap_m"].get<double>());
  const auto lin = model->linearize(eq.x, eq.u).sys;
  const json& b = v["bode"];
  for (size_t i = 0; i < b["omega_rad_s"].size(); i += 29) {
    const double w = b["omega_rad_s"][i];
    const std::complex<double> jw(0.0, w);
    const Eigen::MatrixXcd M = jw * Eigen::MatrixXcd::Identity(3, 3) - lin.A.cast<std::complex<double>>();
    const std::complex<double> P = (lin.C.cast<std::complex<double>>() * M.partialPivLu().solve(lin.B.cast<std::complex<double>>()))(0, 0);
    const std::complex<double> C = Kp * s * (1.0 + Td * jw / (tau * jw + 1.0));
    EXPECT_NEAR(b["continuous"]["magnitude_dB"][i].get<double>(), 20 * std::log10(std::abs(C * P)), 1e-8) << "w = " << w;
  }
  EXPECT_NEAR(v["input_offset"].get<double>(), 0.295 - eq.u, 1e-12);

  // The same PD as a transfer function Kp s ((tau + Td) s + 1)/(tau s + 1) and as its
  // state-space realization. Both are discretized by Tustin, the PD's filter by backward Euler:
  // so the continuous loops agree with the PD's, the discrete ones with each other.
  const json tf = {{"type", "transfer-function"},
                   {"parameters", {{"num", {Kp * s * (tau + Td), Kp * s}}, {"den", {tau, 1.0}}, {"offset", 0.295}}}};
  const double D = Kp * s * (tau + Td) / tau;
  const json ss = {{"type", "state-space"},
                   {"parameters", {{"A", {{-1.0 / tau}}}, {"B", {{1.0}}}, {"C", {{(Kp * s - D) / tau}}}, {"D", {{D}}}, {"offset", 0.295}}}};
  json discrete_poles;
  for (const json& other : {tf, ss}) {
    const json o = views(experiment("cauca-lowcost", other, ref));
    ASSERT_EQ(o["bode"]["omega_rad_s"].size(), b["omega_rad_s"].size());
    EXPECT_NEAR(o["bode"]["omega_rad_s"][0].get<double>(), b["omega_rad_s"][0].get<double>(), 1e-9);
    for (size_t i = 0; i < b["omega_rad_s"].size(); i += 13)
      EXPECT_NEAR(o["bode"]["continuous"]["magnitude_dB"][i].get<double>(), b["continuous"]["magnitude_dB"][i].get<double>(), 1e-6);
    EXPECT_NEAR(o["margins"]["continuous"]["phase_margin_deg"].get<double>(), v["margins"]["continuous"]["phase_margin_deg"].get<double>(), 1e-6);
    expect_same(complexes(o["pole_zero"]["continuous"]["poles"]), complexes(v["pole_zero"]["continuous"]["poles"]), 1e-6);
    if (discrete_poles.is_null()) discrete_poles = o["pole_zero"]["discrete"]["poles"];
    else expect_same(complexes(o["pole_zero"]["discrete"]["poles"]), complexes(discrete_poles), 1e-6);
  }
}

// A student's state-space law fed (s·r, s·y) sees the absolute reference and gap: the same PD
// written that way predicts what its error form predicts, on a step too; and fed back on the
// measurement only, with the reference folded into its offset, it settles where the error form
// does (before, the constant s·g0 on both inputs was dropped: 67 mm predicted for 9 mm).
TEST(DesignViews, AStudentsTwoInputLawIsModelledOnTheAbsoluteSignals) {
  const double Kp = -1440.0, Td = 0.0534, tau = 0.002, offset = 10.95;
  const double D = Kp * (tau + Td) / tau, C = (Kp - D) / tau;
  const json tf = {{"type", "transfer-function"}, {"parameters", {{"num", {Kp * (tau + Td), Kp}}, {"den", {tau, 1.0}}, {"offset", offset}}}};
  const json two = {{"type", "state-space"},
                    {"parameters", {{"A", {{-1.0 / tau}}}, {"B", {{1.0, -1.0}}}, {"C", {{C}}}, {"D", {{D, -D}}},
                                    {"input", "reference-and-measurement"}, {"offset", offset}}}};
  const json step = {{"type", "steps"}, {"initial_m", 0.009}, {"steps", {{{"time_s", 0.5}, {"value_m", 0.00901}}}}};
  const json a = views(experiment("quanser-maglev", tf, step, 1.5)), b = views(experiment("quanser-maglev", two, step, 1.5));
  EXPECT_NEAR(b["operating_gap_m"].get<double>(), a["operating_gap_m"].get<double>(), 1e-12);
  ASSERT_EQ(a["prediction"]["gap_m"].size(), b["prediction"]["gap_m"].size());
  for (size_t i = 0; i < a["prediction"]["gap_m"].size(); ++i) {
    EXPECT_NEAR(b["prediction"]["gap_m"][i].get<double>(), a["prediction"]["gap_m"][i].get<double>(), 1e-9) << i;
    EXPECT_NEAR(b["prediction"]["u"][i].get<double>(), a["prediction"]["u"][i].get<double>(), 1e-6) << i;
  }
  // on the measurement alone: u = offset + Kp·r0 − C(s)·y, the same law for r = r0
  json meas = two;
  meas["parameters"]["B"] = {{0.0, -1.0}};
  meas["parameters"]["D"] = {{0.0, -D}};
  meas["parameters"]["offset"] = offset + Kp * 0.009;
  const json constant = {{"type", "constant"}, {"value_m", 0.009}};
  const json c1 = views(experiment("quanser-maglev", tf, constant, 1.0)), c2 = views(experiment("quanser-maglev", meas, constant, 1.0));
  EXPECT_NEAR(c2["operating_gap_m"].get<double>(), c1["operating_gap_m"].get<double>(), 1e-9);
  EXPECT_NEAR(c2["prediction"]["gap_m"].back().get<double>(), c1["prediction"]["gap_m"].back().get<double>(), 1e-9);
  EXPECT_NEAR(c2["prediction"]["u"].back().get<double>(), c1["prediction"]["u"].back().get<double>(), 1e-6);
  EXPECT_LT(std::abs(c1["operating_gap_m"].get<double>() - 0.009), 1e-4) << "a PD's small steady-state error";
}

// A big student controller is refused before its views cost O(n³) per frequency.
TEST(DesignViews, AControllerOfManyStatesIsRefused) {
  json A = json::array(), B = json::array(), C = json::array({json::array()});
  for (int i = 0; i < 40; ++i) {
    json row = json::array();
    for (int j = 0; j < 40; ++j) row.push_back(i == j ? -100.0 : 0.0);
    A.push_back(row);
    B.push_back({1.0});
    C[0].push_back(1.0);
  }
  const json ss = {{"type", "state-space"}, {"parameters", {{"A", A}, {"B", B}, {"C", C}, {"offset", 10.95}}}};
  const std::string why = refusal(experiment("quanser-maglev", ss, {{"type", "constant"}, {"value_m", 0.009}}), json::object());
  EXPECT_NE(why.find("at most 24 states; this one has 40"), std::string::npos) << why;
}

TEST(DesignViews, ALocusOverKpIsTheLoopGainLocusScaled) {
  const json pd = {{"type", "pd"}, {"parameters", {{"Kp", -0.643}, {"Td_s", 0.079}, {"offset", 0.295}, {"error_unit", "cm"}}}};
  const json doc = experiment("cauca-lowcost", pd, {{"type", "constant"}, {"value_m", 0.005}});
  const json kp = views(doc, {{"locus", {{"parameter", "Kp"}, {"from", -0.0643}, {"to", -6.43}, {"points", 9}}}})["locus"];
  const json lg = views(doc, {{"locus", {{"parameter", "loop_gain"}, {"from", 0.1}, {"to", 10.0}, {"points", 9}}}})["locus"];
  ASSERT_EQ(kp["branches"].size(), lg["branches"].size());
  for (size_t k = 0; k < 9; ++k) {
    EXPECT_NEAR(kp["values"][k].get<double>() / -0.643, lg["values"][k].get<double>(), 1e-12);
    json a = json::array(), b = json::array();
    for (size_t br = 0; br < kp["branches"].size(); ++br) {
      a.push_back(kp["branches"][br][k]);
      b.push_back(lg["branches"][br][k]);
    }
    expect_same(complexes(a), complexes(b), 1e-6);
  }
}

TEST(DesignViews, DesignedLawsShowTheirDesignsPoles) {
  const json ref = {{"type", "constant"}, {"value_m", 0.009}};
  {
    const json doc = experiment("quanser-maglev", {{"type", "lqr-integral-observer"}, {"from_paper", "cori"}}, ref);
    const auto ex = parse_experiment(doc);
    const auto& d = dynamic_cast<const maglev::control::LqrIntegralObserverController&>(*ex.controller).design();
    const json v = design_views(ex, json::object());
    std::vector<std::complex<double>> want(d.closed_loop_poles.begin(), d.closed_loop_poles.end());
    std::sort(want.begin(), want.end(), [](auto x, auto y) { return x.real() != y.real() ? x.real() < y.real() : x.imag() < y.imag(); });
    expect_same(complexes(v["pole_zero"]["continuous"]["poles"]), want, 1e-6);
    EXPECT_EQ(v["pole_zero"]["observer_poles"].size(), 2u);
    EXPECT_EQ(v["locus"]["parameter"], "loop_gain");
    EXPECT_EQ(v["loop"]["open_loop_unstable_poles"], 1) << "the maglev's own unstable pole";
    // the integral: the prediction of a constant reference stays at it
    for (const auto& g : v["prediction"]["gap_m"]) EXPECT_NEAR(g.get<double>(), 0.009, 1e-12);
  }
  {
    const json doc = experiment("quanser-maglev", {{"type", "state-feedback"}, {"from_paper", "crem"}}, ref);
    const auto ex = parse_experiment(doc);
    const auto& d = dynamic_cast<const maglev::control::StateFeedbackController&>(*ex.controller).design();
    const json v = design_views(ex, {{"locus", {{"parameter", "Q[0]"}, {"points", 5}}}});
    std::vector<std::complex<double>> want(d.closed_loop_poles.begin(), d.closed_loop_poles.end());
    std::sort(want.begin(), want.end(), [](auto x, auto y) { return x.real() != y.real() ? x.real() < y.real() : x.imag() < y.imag(); });
    expect_same(complexes(v["pole_zero"]["continuous"]["poles"]), want, 1e-6);
    // the middle of the locus (Q[0] at its nominal value, from /10 to x10 in 5 log steps) is the design
    const json& l = v["locus"];
    EXPECT_EQ(l["skipped"], 0);
    json mid = json::array();
    for (const auto& br : l["branches"]) mid.push_back(br[2]);
    expect_same(complexes(mid), want, 1e-6);
  }
}

TEST(DesignViews, RefusalsNameTheField) {
  const json doc = experiment("ecp-730", kFl, kStep);
  EXPECT_NE(refusal(doc, {{"locus", {{"parameter", "nope"}}}}).find("locus.parameter"), std::string::npos);
  EXPECT_NE(refusal(doc, {{"locus", {{"parameter", "nope"}}}}).find("k1"), std::string::npos) << "lists what can be swept";
  EXPECT_NE(refusal(doc, {{"locus", {{"points", 100000}}}}).find("locus.points"), std::string::npos);
  EXPECT_NE(refusal(doc, {{"locus", {{"from", 1.0}}}}).find("locus.to"), std::string::npos);
  EXPECT_NE(refusal(doc, {{"locus", {{"from", 1.0}, {"to", 1.0}}}}).find("locus.to"), std::string::npos);
  EXPECT_NE(refusal(doc, {{"bode_points", 5}}).find("bode_points"), std::string::npos);
  EXPECT_NE(refusal(doc, {{"colour", "red"}}).find("colour"), std::string::npos);
  EXPECT_NE(refusal(doc, {{"locus", "k1"}}).find("locus"), std::string::npos);
  const json open = experiment("ecp-730", {{"type", "open-loop"}, {"parameters", {{"profile", {{"type", "constant"}, {"value", 1.0}}}}}}, kStep);
  const std::string why = refusal(open, json::object());
  EXPECT_NE(why.find("controller.type"), std::string::npos) << why;
  EXPECT_NE(why.find("no linear design"), std::string::npos) << why;
}
