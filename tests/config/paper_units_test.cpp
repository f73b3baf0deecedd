// Seed 002's designs in the paper's units (PLANTS.md, "Which units the paper's weights are in"):
// `cori` and `crem` are the weights read with the position in mm, written as SI weights;
// `cori-si` and `crem-si` the literal SI reading. Each gain is checked against a second method
// written here from PLANTS.md's model alone (the analytic linearization and a Newton–Kleinman
// iteration on the Riccati equation, no code of the control library), and the mm designs
// against PLANTS.md's gains (computed there with an independent numpy LQR). Also: parameters
// beside from_paper that choose another way to the gain replace the paper's.
#include "maglev/config/experiment.h"
#include "maglev/control/lqr_integral_observer.h"
#include "maglev/control/state_feedback.h"

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

using maglev::config::ConfigError;
using maglev::config::json;
using maglev::config::parse_experiment;

namespace {

// quanser-maglev at z = 9 mm (PLANTS.md), in the designs' order (z, i, v); with `integral`, the
// state x_i with dx_i/dt = z_d - z appended.
struct Linear {
  Eigen::MatrixXd A, B;
};
Linear quanser(bool integral) {
  const double R = 9.72, Lc = 0.41, m = 0.068, Km = 8.5e-5, g = 9.79, z = 0.009;
  const double i = z * std::sqrt(2 * m * g / Km);
  const int n = integral ? 4 : 3;
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n), B = Eigen::MatrixXd::Zero(n, 1);
  A(0, 2) = 1;                             // dz = v
  A(1, 1) = -R / Lc;                       // di = (u - R i) / Lc
  A(2, 0) = Km / m * i * i / (z * z * z);  // dv = g - Km/(2m) (i/z)^2
  A(2, 1) = -Km / m * i / (z * z);
  B(1, 0) = 1 / Lc;
  if (integral) A(3, 0) = -1;
  return {A, B};
}

// X with A'X + XA + W = 0 (a Kronecker solve).
Eigen::MatrixXd lyapunov(const Eigen::MatrixXd& A, const Eigen::MatrixXd& W) {
  const auto n = A.rows();
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n, n);
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(n * n, n * n);
  for (Eigen::Index r = 0; r < n; ++r)
    for (Eigen::Index c = 0; c < n; ++c) {
      M.block(r * n, c * n, n, n) += A(c, r) * I;   // (A' ⊗ I) acting on vec(X)
      M.block(r * n, c * n, n, n) += (r == c ? 1.0 : 0.0) * A.transpose();
    }
  const Eigen::VectorXd w = Eigen::Map<const Eigen::VectorXd>(W.data(), n * n);
  const Eigen::VectorXd x = M.fullPivLu().solve(-w);
  const Eigen::MatrixXd X = Eigen::Map<const Eigen::MatrixXd>(x.data(), n, n);
  return (X + X.transpose()) / 2;
}

// The LQR gain by Newton–Kleinman from a stabilizing K0: K = R^-1 B' P with P of
// (A - BK)'P + P(A - BK) + Q + K'RK = 0, iterated to convergence.
Eigen::MatrixXd newton_kleinman(const Linear& s, const Eigen::VectorXd& q, double r, Eigen::MatrixXd K) {
  const Eigen::MatrixXd Q = q.asDiagonal();
  for (int it = 0; it < 200; ++it) {
    const Eigen::MatrixXd P = lyapunov(s.A - s.B * K, Q + K.transpose() * r * K);
    const Eigen::MatrixXd next = s.B.transpose() * P / r;
    const double change = (next - K).norm() / next.norm();
    K = next;
    if (change < 1e-14) break;
  }
  return K;
}

json document(const std::string& type, const std::string& design) {
  return {{"plant", {{"preset", "quanser-maglev"}}},
          {"controller", {{"type", type}, {"from_paper", design}}},
          {"reference", {{"type", "constant"}, {"value_m", 0.009}}},
          {"sample_time_s", 0.001},
          {"duration_s", 1}};
}

Eigen::MatrixXd gain_of(const json& doc) {
  auto ex = parse_experiment(doc);
  if (auto* c = dynamic_cast<maglev::control::LqrIntegralObserverController*>(ex.controller.get())) return c->design().K;
  return dynamic_cast<maglev::control::StateFeedbackController&>(*ex.controller).design().K;
}

void expect_close(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, double rel, const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  for (Eigen::Index k = 0; k < a.size(); ++k)
    EXPECT_NEAR(a(k), b(k), rel * std::abs(b(k))) << what << " K[" << k << "]: " << a << " vs " << b;
}

// A stabilizing start for Newton–Kleinman: a deliberately rough gain found by hand on the
// analytic model (poles of A - BK all in the left half plane, checked).
Eigen::MatrixXd start(const Linear& s, const Eigen::MatrixXd& near) {
  Eigen::MatrixXd K = near * 1.3;
  const Eigen::VectorXcd poles = (s.A - s.B * K).eigenvalues();
  for (Eigen::Index k = 0; k < poles.size(); ++k) EXPECT_LT(poles(k).real(), 0.0) << "the start does not stabilize";
  return K;
}

}  // namespace

TEST(PaperUnits, EachSeed002DesignIsTheLqrOfItsWeights) {
  struct Case {
    const char* type;
    const char* name;
    std::vector<double> q;
    bool integral;
  };
  for (const Case& c : {Case{"lqr-integral-observer", "cori", {1e8, 1, 1e6, 1e9}, true},
                        Case{"lqr-integral-observer", "cori-si", {100, 1, 1, 1000}, true},
                        Case{"state-feedback", "crem", {1e9, 1, 1e6}, false},
                        Case{"state-feedback", "crem-si", {1000, 1, 1}, false}}) {
    const Eigen::MatrixXd K = gain_of(document(c.type, c.name));
    const Linear s = quanser(c.integral);
    const Eigen::VectorXd q = Eigen::Map<const Eigen::VectorXd>(c.q.data(), static_cast<Eigen::Index>(c.q.size()));
    expect_close(K, newton_kleinman(s, q, 1.0, start(s, K)), 1e-6, c.name);
    // the stored parameters say which reading it is
    const auto ex = parse_experiment(document(c.type, c.name));
    EXPECT_EQ(ex.document["controller"]["parameters"]["Q"], json(c.q)) << c.name;
  }
  // PLANTS.md's figures for the mm reading (numpy), on (z, i, v[, x_i]).
  Eigen::MatrixXd cori(1, 4), crem(1, 3);
  cori << -29094.8, 118.377, -1144.49, 31622.8;
  crem << -48559.3, 125.414, -1274.44;
  expect_close(gain_of(document("lqr-integral-observer", "cori")), cori, 1e-5, "cori vs PLANTS.md");
  expect_close(gain_of(document("state-feedback", "crem")), crem, 1e-5, "crem vs PLANTS.md");
  // The SI reading's integral pole: -0.026 rad/s (PLANTS.md); the mm reading's slowest -3.33.
  for (const auto& [name, slowest] : {std::pair{"cori-si", -0.026}, std::pair{"cori", -3.33}}) {
    const Linear s = quanser(true);
    const Eigen::VectorXcd p = (s.A - s.B * gain_of(document("lqr-integral-observer", name))).eigenvalues();
    double worst = -1e9;
    for (Eigen::Index k = 0; k < p.size(); ++k) worst = std::max(worst, p(k).real());
    EXPECT_NEAR(worst, slowest, 0.005 + 0.01 * std::abs(slowest)) << name;
  }
}

TEST(PaperUnits, ParametersThatChooseAnotherWayToTheGainReplaceThePapers) {
  // K on top of CREM: the paper's Q and R give way.
  json doc = document("state-feedback", "crem");
  doc["controller"]["parameters"] = {{"K", {-30000.0, 100.0, -1000.0}}};
  auto ex = parse_experiment(doc);
  Eigen::MatrixXd want(1, 3);
  want << -30000.0, 100.0, -1000.0;
  expect_close(gain_of(doc), want, 1e-12, "K over crem");
  EXPECT_FALSE(ex.document["controller"]["parameters"].contains("Q")) << ex.document.dump();
  EXPECT_EQ(ex.document["controller"]["from_paper"], "crem");
  EXPECT_EQ(ex.document["controller"]["parameters"]["velocity_filter_tau_s"], 0.004) << "the rest of the design stays";
  // Poles on top of CORi: placed, the paper's observer kept.
  doc = document("lqr-integral-observer", "cori");
  doc["controller"]["parameters"] = {{"poles", {-60.0, {-40.0, 30.0}, {-40.0, -30.0}, -5.0}}};
  ex = parse_experiment(doc);
  const Linear s = quanser(true);
  const Eigen::VectorXcd p = (s.A - s.B * gain_of(doc)).eigenvalues();
  std::vector<double> re;
  for (Eigen::Index k = 0; k < p.size(); ++k) re.push_back(p(k).real());
  std::sort(re.begin(), re.end());
  EXPECT_NEAR(re[0], -60.0, 1e-6);
  EXPECT_NEAR(re[3], -5.0, 1e-6);
  EXPECT_EQ(ex.document["controller"]["parameters"]["observer_poles"], json({{-160.0, 100.0}, {-160.0, -100.0}}));
  // Other weights on top of CORi: the same way, replaced key by key (R stays the paper's).
  doc["controller"]["parameters"] = {{"Q", {1e7, 1, 1e5, 1e8}}};
  ex = parse_experiment(doc);
  EXPECT_EQ(ex.document["controller"]["parameters"]["R"], 1.0);
  // Two ways in the same parameters: refused, naming both.
  doc["controller"]["parameters"] = {{"K", {1.0, 1.0, 1.0, 1.0}}, {"Q", {1, 1, 1, 1}}};
  try {
    parse_experiment(doc);
    ADD_FAILURE() << "K and Q together accepted";
  } catch (const ConfigError& e) {
    bool named = false;
    for (const auto& i : e.issues())
      if (i.path == "controller.parameters" && i.message.find("K") != std::string::npos &&
          i.message.find("Q/R") != std::string::npos)
        named = true;
    EXPECT_TRUE(named) << e.what();
  }
}
