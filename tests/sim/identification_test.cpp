// The identification experiments (docs/identification.md): each one runs on a simulated rig
// whose true parameters are set away from the nominal ones, and must recover them from what
// the rig measures. The tolerances are stated beside each check, with why.
#include "test_paths.h"
#include "maglev/sim/identification.h"

#include "maglev/config/experiment.h"
#include "maglev/control/nominal_model.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iostream>
#include <string>

using namespace maglev;
using config::json;

namespace {

constexpr double kPi = 3.14159265358979323846;

// The nominal values (the controller's model in every test: the student's starting point).
const double kCNominal = 1.2523e-4, kMass = 0.0282, kG = 9.81, kR = 11.3;
const double kEcpMass = 0.14099, kA = 0.0717184, kB = 16163.0;

double rel(double got, double want) { return std::abs(got - want) / std::abs(want); }

// Runs a document and prints its fit (so that a failure shows the numbers).
json identify(const json& doc) {
  json out = sim::run_identification(doc);
  std::cout << "[ fit      ] " << out["fit"].dump() << "\n";
  if (!out["warnings"].empty()) std::cout << "[ warnings ] " << out["warnings"].dump() << "\n";
  return out;
}

// The refusal of a document: its issues' paths.
std::vector<std::string> refused_paths(const json& doc) {
  try {
    sim::run_identification(doc);
  } catch (const config::ConfigError& e) {
    std::vector<std::string> paths;
    for (const auto& i : e.issues()) paths.push_back(i.path);
    return paths;
  }
  ADD_FAILURE() << "the document was accepted: " << doc.dump();
  return {};
}
bool has_path(const std::vector<std::string>& paths, const std::string& p) {
  return std::find(paths.begin(), paths.end(), p) != paths.end();
}
std::string joined(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += x + "; ";
  return s;
}

json example(const std::string& name) {
  std::ifstream f(std::string(MAGLEV_SOURCE_DIR) + "/examples/identification/" + name);
  return json::parse(f);
}

}  // namespace

// ---- the analysis pieces --------------------------------------------------------------------

TEST(IdentificationAnalysis, LineFitIsExactOnALine) {
  const auto L = sim::fit_line({0.1, 0.2, 0.4, 0.8}, {0.1 * 3 - 2, 0.2 * 3 - 2, 0.4 * 3 - 2, 0.8 * 3 - 2});
  EXPECT_NEAR(L.slope, 3.0, 1e-12);
  EXPECT_NEAR(L.intercept, -2.0, 1e-12);
  EXPECT_NEAR(L.rms_residual, 0.0, 1e-12);
  EXPECT_THROW(sim::fit_line({1.0, 1.0}, {1.0, 2.0}), control::ParameterError);
}

TEST(IdentificationAnalysis, DampingFromOvershootInvertsTheSecondOrderFormula) {
  // ζ = 0.5: OS = exp(−πζ/sqrt(1 − ζ²)) = exp(−π/sqrt(3)) = 0.16303.
  EXPECT_NEAR(sim::damping_from_overshoot(std::exp(-kPi / std::sqrt(3.0))), 0.5, 1e-12);
  EXPECT_TRUE(std::isnan(sim::damping_from_overshoot(0.0)));
  EXPECT_TRUE(std::isnan(sim::damping_from_overshoot(1.2)));
}

TEST(IdentificationAnalysis, SampledOvershootTendsToTheContinuousOneAndShowsTheHoldDelay) {
  const double kp = 1124, c1 = 12, wn = std::sqrt(kp), zeta = c1 / (2 * wn);
  const double os_cont = std::exp(-kPi * zeta / std::sqrt(1 - zeta * zeta));   // 0.5647
  sim::StepModel fine;   // linear, a 10 µs sample: the hold's delay (5 µs) is negligible
  fine.kp = kp;
  fine.sample_time_s = 1e-5;
  fine.samples = 300'000;
  EXPECT_NEAR(sim::sampled_overshoot(c1, fine), os_cont, 2e-4);
  // At 1 ms the half-sample delay of the hold removes about kp·Ts/2 = 0.562 1/s of damping: the
  // sampled overshoot is that of c1 − 0.562 in the continuous formula (to within 0.05 1/s).
  sim::StepModel lin;
  lin.kp = kp;
  const double os_1ms = sim::sampled_overshoot(c1, lin);
  EXPECT_NEAR(2 * wn * sim::damping_from_overshoot(os_1ms), c1 - kp * 1e-3 / 2, 0.05);
  // The inversion finds c1 back, and refuses an overshoot no c1 gives.
  EXPECT_NEAR(sim::c1_from_sampled_overshoot(os_1ms, lin), c1, 1e-6);
  EXPECT_TRUE(std::isnan(sim::c1_from_sampled_overshoot(-0.1, lin)));
  // The nonlinear sampled model (1 → 2 cm, a = 7.17 cm): the held force falls as the magnet rises
  // within a sample, (y_k + a)⁴/(y + a)⁴, which adds about 2·g·Ts/(y + a) ≈ 0.2 1/s of damping.
  sim::StepModel nl = lin;
  nl.a_m = kA;
  nl.from_m = 0.01;
  nl.to_m = 0.02;
  const double os_nl = sim::sampled_overshoot(c1, nl);
  EXPECT_LT(os_nl, os_1ms);
  EXPECT_NEAR(sim::c1_from_sampled_overshoot(os_nl, lin) - c1, 2 * kG * 1e-3 / (0.02 + kA), 0.1);
  EXPECT_NEAR(sim::c1_from_sampled_overshoot(os_nl, nl), c1, 1e-6);
}

TEST(IdentificationAnalysis, CancellingLawIsEquationSix) {
  sim::CancellingLawController c(kEcpMass, kG, kA, kB, 1124, 1e-3, -3.5, 3.5);
  control::Measurement m;
  m.gap_m = 0.01;
  const double y = 0.01, r = 0.02;
  const double want = kEcpMass * kB * std::pow(y + kA, 4) * (1124 * (r - y) + kG);
  EXPECT_NEAR(c.step(m, r).value, want, 1e-12);
  // At rest at r it is the static law of eq. 5.
  EXPECT_NEAR(c.step(m, y).value, kEcpMass * kG * kB * std::pow(y + kA, 4), 1e-12);
  m.gap_m = NAN;
  EXPECT_EQ(c.step(m, r).status, control::StepStatus::invalid_measurement);
}

// ---- equilibrium sweep (seed 000) -----------------------------------------------------------

// True c 10 % above the nominal the holding controller is designed on; the true amplifier is the
// nominal one (11.78 V, dead zone 0.0692), so eq. 18's line is u = 0.0692 + R·y·sqrt(m g/c)/Ga.
TEST(IdentificationEquilibriumSweep, RecoversTheForceConstantAndTheLineOfEq18) {
  const double c_true = 1.1 * kCNominal;
  const json doc = {{"identification", {{"type", "equilibrium-sweep"}}},
                    {"plant", {{"preset", "cauca-lowcost"}, {"parameters", {{"force_constant_N_m2_A2", c_true}}}}}};
  const json out = identify(doc);
  ASSERT_EQ(out["points"].size(), 7u);
  for (const auto& p : out["points"]) EXPECT_TRUE(p["held"].get<bool>()) << p.dump();
  // Noise-free, the integral action puts the ball exactly at each gap and the rig settles to
  // the true equilibrium: the fits are exact to the settling left after 2 s (< 1e-4 relative);
  // 0.1 % is asked.
  const double c = out["fit"]["force_constant"]["c_N_m2_A2"].get<double>();
  EXPECT_LT(rel(c, c_true), 1e-3) << c;
  const double slope_true = kR * std::sqrt(kMass * kG / c_true) / 11.78 / 100.0;   // per cm
  const auto& line = out["fit"]["equilibrium_line"];
  EXPECT_LT(rel(line["slope_per_cm"].get<double>(), slope_true), 1e-3) << line.dump();
  EXPECT_NEAR(line["intercept"].get<double>(), 0.0692, 1e-4) << line.dump();
  EXPECT_LT(out["fit"]["force_constant"]["residuals_N"]["rms"].get<double>(), 1e-4 * kMass * kG);
}

// Sensor noise 50 µm (σ) on the measured gap. c comes from the mean gap and mean current:
// 1000 samples leave about 1.6 µm on each mean gap (0.06 % of 2.5 mm, 0.13 % on c) and the
// current ripple biases mean(i)² against mean(i²) by (σ_i/i)², well below 1 %: 1 % is asked.
// The line of eq. 18 is a regression of the mean command, and the noise that the holding law
// passes to the command is rectified by the amplifier's dead zone and the clamp at u = 0 (the
// mean of G(u) is not G of the mean u): the intercept falls and the slope rises, most at small
// gaps where the command is closest to the dead zone. 5 % on the slope and 0.01 on the
// intercept. At 1.5 mm the noise (3 % of the gap) makes the ball touch the magnet: that point
// may be lost (it is reported and left out); at least 5 of the 7 must be held.
TEST(IdentificationEquilibriumSweep, WithSensorNoiseRecoversWithinTheNoise) {
  const double c_true = 1.1 * kCNominal;
  const json doc = {{"identification", {{"type", "equilibrium-sweep"}}},
                    {"plant", {{"preset", "cauca-lowcost"}, {"seed", 7},
                               {"parameters", {{"force_constant_N_m2_A2", c_true}, {"noise_std_m", 5e-5}}}}}};
  const json out = identify(doc);
  int held = 0;
  for (const auto& p : out["points"]) {
    if (p["held"].get<bool>()) ++held;
    else EXPECT_EQ(p["target_gap_m"].get<double>(), 0.0015) << p.dump();
  }
  EXPECT_GE(held, 5);
  const double c = out["fit"]["force_constant"]["c_N_m2_A2"].get<double>();
  EXPECT_LT(rel(c, c_true), 0.01) << c;
  const double slope_true = kR * std::sqrt(kMass * kG / c_true) / 11.78 / 100.0;
  const auto& line = out["fit"]["equilibrium_line"];
  EXPECT_LT(rel(line["slope_per_cm"].get<double>(), slope_true), 0.05) << line.dump();
  EXPECT_NEAR(line["intercept"].get<double>(), 0.0692, 0.01) << line.dump();
}

// ---- amplifier map (seed 000) ---------------------------------------------------------------

// True G(u) = 12.5 V·max(0, u − 0.08) against the nominal 11.78 V and 0.0692; R is the
// nominal (the ohmmeter's) value. Every settled current is G(u)/R to what the transient leaves
// after 0.5 s (it decays as exp(−t·R/L1), L1/R = 40 ms: 4e-6 of the step): 1e-4 relative on the
// gain and 1e-5 on the dead zone are asked.
TEST(IdentificationAmplifierMap, RecoversGainAndDeadZone) {
  const json doc = {{"identification", {{"type", "amplifier-map"}}},
                    {"plant", {{"preset", "cauca-lowcost"},
                               {"parameters", {{"amplifier_gain_V", 12.5}, {"amplifier_dead_zone", 0.08}}}}}};
  const json out = identify(doc);
  ASSERT_EQ(out["points"].size(), 10u);
  const auto& amp = out["fit"]["amplifier"];
  EXPECT_LT(rel(amp["gain_V"].get<double>(), 12.5), 1e-4) << amp.dump();
  EXPECT_NEAR(amp["dead_zone"].get<double>(), 0.08, 1e-5) << amp.dump();
  // The ball is absent: nothing moved.
  EXPECT_TRUE(out["warnings"].empty()) << out["warnings"].dump();
  // A duty inside the dead zone gives no current and is left out of the fit.
  const json doc2 = {{"identification", {{"type", "amplifier-map"}, {"inputs", {0.05, 0.3, 0.6}}}},
                     {"plant", doc["plant"]}};
  const json out2 = identify(doc2);
  EXPECT_FALSE(out2["points"][0]["used_in_fit"].get<bool>());
  EXPECT_NEAR(out2["points"][0]["coil_current_A"].get<double>(), 0.0, 1e-9);
  EXPECT_NEAR(out2["fit"]["amplifier"]["dead_zone"].get<double>(), 0.08, 1e-5);
}

// With 10 mA (σ) of noise on the measured current, 100 samples per point leave 1 mA on each
// mean current (11 mV of G against 0.25 … 11 V; over 10 points about 0.1 % on the gain and
// 1e-4 on the dead zone at 1 σ): the gain within 1 %, the dead zone within 0.001.
TEST(IdentificationAmplifierMap, WithCurrentNoiseRecoversWithinTheNoise) {
  const json doc = {{"identification", {{"type", "amplifier-map"}}},
                    {"plant", {{"preset", "cauca-lowcost"}, {"seed", 3},
                               {"parameters", {{"amplifier_gain_V", 12.5}, {"amplifier_dead_zone", 0.08},
                                               {"current_noise_std_A", 0.01}}}}}};
  const json out = identify(doc);
  const auto& amp = out["fit"]["amplifier"];
  EXPECT_LT(rel(amp["gain_V"].get<double>(), 12.5), 0.01) << amp.dump();
  EXPECT_NEAR(amp["dead_zone"].get<double>(), 0.08, 0.001) << amp.dump();
}

// ---- static sweep (seed 001) ----------------------------------------------------------------

// True a 2 % below and b 3 % above the nominal the FL-PI controller uses; no dry friction and
// no quantization, so the integral action holds each height exactly and the mean command is
// the true static u = m g b (y + a)⁴: the fit is exact to the settling left after 5 s; a and b
// within 0.1 % are asked.
TEST(IdentificationStaticSweep, RecoversAandBWithoutFriction) {
  const double a_true = 0.98 * kA, b_true = 1.03 * kB;
  const json doc = {{"identification", {{"type", "static-sweep"}}},
                    {"plant", {{"preset", "ecp-730"},
                               {"parameters", {{"a_m", a_true}, {"b_V_N_m4", b_true},
                                               {"static_friction_ratio", 0.0}, {"coulomb_friction_ratio", 0.0},
                                               {"quantization_m", 0.0}}}}}};
  const json out = identify(doc);
  ASSERT_EQ(out["points"].size(), 10u);
  for (const auto& p : out["points"]) EXPECT_TRUE(p["held"].get<bool>()) << p.dump();
  const auto& law = out["fit"]["force_law"];
  EXPECT_LT(rel(law["a_m"].get<double>(), a_true), 1e-3) << law.dump();
  EXPECT_LT(rel(law["b_V_N_m4"].get<double>(), b_true), 1e-3) << law.dump();
}

// The preset's rig: stick-slip friction (F_s = 0.2 m g, F_c = 0.1 m g) and 80 µm quantization.
// A stuck magnet is held by any command whose force is within ±F_s of the weight, so the
// averaged command is off the static map by up to ±20 % at each height (and at 3.82 cm the
// integrator runs to the 3.5 V limit before the magnet breaks away: that point is left out).
// The fit runs and reports finite values, only loosely right (a about −3 %, b about +14 % with
// this seed; the bias is the point of the exercise, docs/identification.md). Checked: a within
// 10 %, b within 40 %.
TEST(IdentificationStaticSweep, WithFrictionRunsAndIsBiased) {
  const json doc = {{"identification", {{"type", "static-sweep"}}},
                    {"plant", {{"preset", "ecp-730"}}}};
  const json out = identify(doc);
  const auto& law = out["fit"]["force_law"];
  ASSERT_TRUE(law["a_m"].is_number()) << out.dump();
  const double a = law["a_m"].get<double>(), b = law["b_V_N_m4"].get<double>();
  EXPECT_TRUE(std::isfinite(a) && std::isfinite(b));
  EXPECT_LT(rel(a, kA), 0.1) << law.dump();
  EXPECT_LT(rel(b, kB), 0.4) << law.dump();
}

// ---- c1 from the step of the cancelling law (seed 001) -------------------------------------

// True c1 = 12.0 against the nominal 8.563 (the law does not use c1); a, b nominal (the law's
// model is the plant), no friction, no quantization, no noise. c1_per_s inverts the overshoot
// on the sampled plant of eq. 3 under the law (the same equations the rig integrates, with the
// model's a): the recovery is exact to the integrators' accuracy; 0.1 % is asked. The paper's
// continuous formula reads 12 − kp·Ts/2 (hold delay, −0.56) + 2·g·Ts/(y + a) (+0.21) ≈ 11.65, and
// the linear sampled model 12.21: both checked within 0.15 1/s.
TEST(IdentificationC1Step, RecoversC1WithoutFrictionAndQuantization) {
  const json doc = {{"identification", {{"type", "c1-step"}}},
                    {"plant", {{"preset", "ecp-730"},
                               {"parameters", {{"c1_per_s", 12.0}, {"static_friction_ratio", 0.0},
                                               {"coulomb_friction_ratio", 0.0}, {"quantization_m", 0.0}}}}}};
  const json out = identify(doc);
  const auto& fit = out["fit"];
  EXPECT_LT(rel(fit["c1_per_s"].get<double>(), 12.0), 1e-3) << fit.dump();
  const double hold = 1124 * 1e-3 / 2, force = 2 * kG * 1e-3 / (0.02 + kA);
  EXPECT_NEAR(fit["c1_continuous_formula_per_s"].get<double>(), 12.0 - hold + force, 0.15) << fit.dump();
  EXPECT_NEAR(fit["c1_linear_sampled_per_s"].get<double>(), 12.0 + force, 0.15) << fit.dump();
  EXPECT_NEAR(fit["final_m"].get<double>(), 0.02, 1e-6);
  // The cancellation worked: the oscillation is at sqrt(kp) (within 2 %).
  EXPECT_NEAR(fit["omega_n_from_peak_time_rad_s"].get<double>(), std::sqrt(1124.0), 0.02 * std::sqrt(1124.0));
  EXPECT_EQ(out["events"]["contact_events"].get<long>(), 0);
  EXPECT_TRUE(out["warnings"].empty()) << out["warnings"].dump();
}

// Sensor noise 50 µm (σ), no friction: the peak is read on a 15-sample moving average (the same
// average is applied to the model's response, so it biases nothing), which leaves about 13 µm
// of noise on a 5.7 mm overshoot, and the final value is a 500-sample mean; the maximum of a
// noisy peak still reads high by about a σ of the average. About 1 % on c1 per run; 3 % is asked.
TEST(IdentificationC1Step, WithSensorNoiseRecoversWithinTheNoise) {
  for (int seed : {1, 2, 3}) {
    const json doc = {{"identification", {{"type", "c1-step"}, {"smoothing_samples", 15}}},
                      {"plant", {{"preset", "ecp-730"}, {"seed", seed},
                                 {"parameters", {{"c1_per_s", 12.0}, {"noise_std_m", 5e-5}, {"static_friction_ratio", 0.0},
                                                 {"coulomb_friction_ratio", 0.0}, {"quantization_m", 0.0}}}}}};
    const json out = identify(doc);
    EXPECT_LT(rel(out["fit"]["c1_per_s"].get<double>(), 12.0), 0.03) << "seed " << seed;
  }
}

// The law's model must be the plant's: with the true a, b 2 % and 3 % off the model, the
// cancellation is imperfect (a steady offset, a shifted ω_n) and c1 reads about 3 % low; given
// the true a, b as identification.model (what the static sweep gives), c1 is exact again.
TEST(IdentificationC1Step, UsesTheModelGivenForTheLaw) {
  const json params = {{"c1_per_s", 12.0}, {"a_m", 0.98 * kA}, {"b_V_N_m4", 1.03 * kB},
                       {"static_friction_ratio", 0.0}, {"coulomb_friction_ratio", 0.0}, {"quantization_m", 0.0}};
  const json off = identify({{"identification", {{"type", "c1-step"}}},
                             {"plant", {{"preset", "ecp-730"}, {"parameters", params}}}});
  EXPECT_GT(rel(off["fit"]["c1_per_s"].get<double>(), 12.0), 0.01) << off["fit"].dump();
  const json on = identify({{"identification", {{"type", "c1-step"}, {"model", {{"a_m", 0.98 * kA}, {"b_V_N_m4", 1.03 * kB}}}}},
                            {"plant", {{"preset", "ecp-730"}, {"parameters", params}}}});
  EXPECT_LT(rel(on["fit"]["c1_per_s"].get<double>(), 12.0), 1e-3) << on["fit"].dump();
  EXPECT_EQ(on["document"]["identification"]["model"]["a_m"].get<double>(), 0.98 * kA);
}

// The preset's rig (dry friction F_s = 0.2 m g, F_c = 0.1 m g, 80 µm quantization): the magnet
// sticks short of the target (about 1 mm at 2 cm), so the overshoot measured against where it
// stopped is larger, and Coulomb friction is not viscous: the c1 read is biased (about 10.6 for
// the true 12.0 with this seed). Checked: it runs and reports a finite c1 within 50 % of the
// true one, and the final value is off the target by more than the quantum (the bias's cause).
TEST(IdentificationC1Step, WithFrictionRunsAndIsBiased) {
  const json doc = {{"identification", {{"type", "c1-step"}}},
                    {"plant", {{"preset", "ecp-730"}, {"parameters", {{"c1_per_s", 12.0}}}}}};
  const json out = identify(doc);
  const auto& fit = out["fit"];
  ASSERT_TRUE(fit["c1_per_s"].is_number()) << fit.dump();
  const double c1 = fit["c1_per_s"].get<double>();
  EXPECT_TRUE(std::isfinite(c1));
  EXPECT_LT(rel(c1, 12.0), 0.5) << fit.dump();
  EXPECT_GT(std::abs(fit["final_m"].get<double>() - 0.02), 80e-6) << fit.dump();
}

// ---- the examples --------------------------------------------------------------------------

TEST(IdentificationExamples, EveryExampleRunsAndFits) {
  for (const char* name : {"equilibrium_sweep.json", "amplifier_map.json", "static_sweep.json", "c1_step.json"}) {
    SCOPED_TRACE(name);
    const json out = sim::run_identification(example(name));
    EXPECT_TRUE(out.contains("fit"));
    EXPECT_FALSE(out["fit"].empty());
  }
}

// ---- refusals --------------------------------------------------------------------------------

TEST(IdentificationDocument, RefusesUnknownTypeWithItsPath) {
  const auto p = refused_paths({{"identification", {{"type", "bode-plot"}}}, {"plant", {{"preset", "ecp-730"}}}});
  EXPECT_TRUE(has_path(p, "identification.type")) << joined(p);
  try {
    sim::run_identification({{"identification", {{"type", "bode-plot"}}}, {"plant", {{"preset", "ecp-730"}}}});
  } catch (const config::ConfigError& e) {
    const json j = e.to_json();
    EXPECT_EQ(j["issues"][0]["value"], "bode-plot");
    EXPECT_NE(j["issues"][0]["message"].get<std::string>().find("equilibrium-sweep"), std::string::npos);
  }
}

TEST(IdentificationDocument, RefusesTheWrongPresetForTheType) {
  EXPECT_TRUE(has_path(refused_paths({{"identification", {{"type", "c1-step"}}}, {"plant", {{"preset", "cauca-lowcost"}}}}),
                       "plant.preset"));
  EXPECT_TRUE(has_path(refused_paths({{"identification", {{"type", "equilibrium-sweep"}}}, {"plant", {{"preset", "ecp-730"}}}}),
                       "plant.preset"));
  EXPECT_TRUE(has_path(refused_paths({{"identification", {{"type", "amplifier-map"}}}, {"plant", {{"preset", "quanser-maglev"}}}}),
                       "plant.preset"));
}

TEST(IdentificationDocument, RefusesAGapOutsideTheTravel) {
  const json doc = {{"identification", {{"type", "equilibrium-sweep"}, {"gaps_m", {0.003, 0.0095, 0.005}}}},
                    {"plant", {{"preset", "cauca-lowcost"}}}};
  try {
    sim::run_identification(doc);
    FAIL() << "accepted";
  } catch (const config::ConfigError& e) {
    ASSERT_EQ(e.issues().size(), 1u) << e.what();
    EXPECT_EQ(e.issues()[0].path, "identification.gaps_m[1]");
    EXPECT_EQ(e.issues()[0].value, "0.0095");
    EXPECT_NE(e.issues()[0].message.find("[0.00125, 0.00775]"), std::string::npos) << e.issues()[0].message;
  }
  // A gap at a stop is refused too (the ball rests there whatever the current).
  EXPECT_TRUE(has_path(refused_paths({{"identification", {{"type", "equilibrium-sweep"}, {"gaps_m", {0.001, 0.005}}}},
                                      {"plant", {{"preset", "cauca-lowcost"}}}}),
                       "identification.gaps_m[0]"));
  // The travel is the true rig's: a c1-step to 12 cm is beyond ecp-730's 10 cm.
  EXPECT_TRUE(has_path(refused_paths({{"identification", {{"type", "c1-step"}, {"to_m", 0.12}}},
                                      {"plant", {{"preset", "ecp-730"}}}}),
                       "identification.to_m"));
}

TEST(IdentificationDocument, RefusesBadFieldTypesUnknownFieldsAndListsEveryProblem) {
  const json doc = {{"identification", {{"type", "static-sweep"}, {"settle_s", "long"}, {"heights_m", 0.02},
                                        {"controller", "pid"}, {"colour", "red"}}},
                    {"plant", {{"preset", "ecp-730"}, {"parameters", {{"mass_kg", -1}}}, {"initial_state", {{"gap_m", 0.01}}}}},
                    {"sample_time_s", "fast"}};
  const auto p = refused_paths(doc);
  for (const char* want : {"identification.settle_s", "identification.heights_m", "identification.controller",
                           "identification.colour", "plant.parameters.mass_kg", "plant.initial_state", "sample_time_s"})
    EXPECT_TRUE(has_path(p, want)) << want << " not in " << joined(p);
  // Missing parts.
  EXPECT_TRUE(has_path(refused_paths({{"plant", {{"preset", "ecp-730"}}}}), "identification"));
  EXPECT_TRUE(has_path(refused_paths({{"identification", {{"type", "c1-step"}}}}), "plant"));
  EXPECT_TRUE(has_path(refused_paths({{"identification", {{"type", "c1-step"}}}, {"plant", {{"preset", "ecp-730"}}}, {"extra", 1}}),
                       "extra"));
  // The model overrides are checked under identification.model.
  EXPECT_TRUE(has_path(refused_paths({{"identification", {{"type", "c1-step"}, {"model", {{"a_m", "x"}}}}},
                                      {"plant", {{"preset", "ecp-730"}}}}),
                       "identification.model.a_m"));
  // A height the model cannot hold within the 3.5 V limit.
  EXPECT_TRUE(has_path(refused_paths({{"identification", {{"type", "static-sweep"}, {"heights_m", {0.01, 0.06}}}},
                                      {"plant", {{"preset", "ecp-730"}}}}),
                       "identification.heights_m[1]"));
}
