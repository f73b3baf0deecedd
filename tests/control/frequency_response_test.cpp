// Tests of freqresp, logspace and margin against hand-computed values.
#include "maglev/control/frequency_response.h"

#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <limits>
#include <numbers>
#include <string>

namespace {

using maglev::control::DesignError;
using maglev::control::freqresp;
using maglev::control::logspace;
using maglev::control::margin;
using maglev::control::Margins;
using maglev::control::Matrix;
using maglev::control::StateSpace;
using maglev::control::TransferFunction;
using maglev::control::Vector;
using cd = std::complex<double>;

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = 180.0 / kPi;

Vector vec(std::initializer_list<double> l) {
  Vector v(static_cast<Eigen::Index>(l.size()));
  Eigen::Index i = 0;
  for (double x : l) v(i++) = x;
  return v;
}

TransferFunction tf(std::initializer_list<double> num, std::initializer_list<double> den,
                    double dt = 0.0) {
  TransferFunction t;
  t.num = vec(num);
  t.den = vec(den);
  t.dt = dt;
  return t;
}

template <class F>
void expect_design_error(F&& f, const std::string& fragment) {
  try {
    f();
    ADD_FAILURE() << "expected DesignError containing '" << fragment << "'";
  } catch (const DesignError& e) {
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos)
        << "message was: " << e.what();
  }
}

TEST(Freqresp, FirstOrderAtCorner) {
  // 1/(s + 1) at ω = 1: 1/(1 + j) → |G| = 1/√2, ∠G = −45°, −10·log10(2) dB.
  const auto g = tf({1}, {1, 1});
  const auto r = freqresp(g, vec({1.0}));
  EXPECT_NEAR(r.magnitude(0), 1.0 / std::sqrt(2.0), 1e-15);
  EXPECT_NEAR(r.phase_deg(0), -45.0, 1e-12);
  EXPECT_NEAR(r.magnitude_dB(0), -10.0 * std::log10(2.0), 1e-12);
  // The same from state space.
  StateSpace s{Matrix::Constant(1, 1, -1.0), Matrix::Ones(1, 1), Matrix::Ones(1, 1),
               Matrix::Zero(1, 1)};
  const auto rs = freqresp(s, vec({1.0, 0.0}));
  EXPECT_NEAR(rs.magnitude(0), 1.0 / std::sqrt(2.0), 1e-15);
  EXPECT_NEAR(rs.phase_deg(0), -45.0, 1e-12);
  EXPECT_NEAR(rs.magnitude(1), 1.0, 1e-15);
  EXPECT_NEAR(rs.phase_deg(1), 0.0, 1e-12);
}

TEST(Freqresp, PhaseIsUnwrapped) {
  // 1/(s + 1)³: phase −3·atan(ω), reaching −269.8° at ω = 1000 without jumping to +90°.
  const auto g = tf({1}, {1, 3, 3, 1});
  const Vector w = logspace(-2, 3, 300);
  const auto r = freqresp(g, w);
  for (Eigen::Index i = 0; i < w.size(); ++i) {
    EXPECT_NEAR(r.phase_deg(i), -3.0 * std::atan(w(i)) * kDeg, 1e-9) << "omega " << w(i);
  }
}

TEST(Freqresp, DiscreteAndNyquist) {
  // 1/(z − 0.5), dt = 0.1 at ω = 5 rad/s (z = e^(0.5j)) and at Nyquist (z = −1: −2/3, 180°).
  const double dt = 0.1;
  const auto g = tf({1}, {1, -0.5}, dt);
  const auto r = freqresp(g, vec({5.0, kPi / dt}));
  const cd want = 1.0 / (std::polar(1.0, 0.5) - 0.5);
  EXPECT_NEAR(r.magnitude(0), std::abs(want), 1e-14);
  EXPECT_NEAR(r.phase_deg(0), std::arg(want) * kDeg, 1e-12);
  EXPECT_NEAR(r.magnitude(1), 2.0 / 3.0, 1e-14);
  EXPECT_NEAR(std::abs(r.phase_deg(1)), 180.0, 1e-9);
  expect_design_error([&] { freqresp(g, vec({1.01 * kPi / dt})); }, "Nyquist");
}

TEST(Freqresp, Errors) {
  const auto g = tf({1}, {1, 0});  // 1/s
  expect_design_error([&] { freqresp(g, vec({-1.0})); }, "omega_rad_s must be finite and >= 0");
  expect_design_error([&] { freqresp(g, vec({std::nan("")})); }, "finite");
  expect_design_error([&] { freqresp(g, vec({0.0})); }, "pole");
  StateSpace s{Matrix::Zero(1, 1), Matrix::Ones(1, 1), Matrix::Ones(1, 1), Matrix::Zero(1, 1)};
  expect_design_error([&] { freqresp(s, vec({0.0})); }, "pole");
  expect_design_error([&] { freqresp(s, vec({1.0}), 1, 0); }, "input index");
  expect_design_error([&] { freqresp(s, vec({1.0}), 0, 3); }, "output index");
}

TEST(Logspace, EndpointsAndSpacing) {
  const Vector w = logspace(-1, 2, 4);
  ASSERT_EQ(w.size(), 4);
  EXPECT_NEAR(w(0), 0.1, 1e-16);
  EXPECT_NEAR(w(1), 1.0, 1e-15);
  EXPECT_NEAR(w(2), 10.0, 1e-14);
  EXPECT_EQ(w(3), 100.0);
  EXPECT_EQ(logspace(0.5, 3, 1)(0), std::pow(10.0, 0.5));
  EXPECT_THROW(logspace(0, 1, 0), DesignError);
}

TEST(Margin, ThirdOrderLagGainMarginOnly) {
  // L(s) = 4/((s+1)(s+2)(s+3)), den = s³ + 6s² + 11s + 6.
  // den(jω) = (6 − 6ω²) + j(11ω − ω³): the phase is −180° where 11ω = ω³, ω = √11, and there
  // den = 6 − 66 = −60, so L = −4/60 and GM = 60/4 = 15 (23.52 dB).
  // |L(0)| = 4/6 < 1 and |L| decreases: no gain crossover, PM = +inf.
  const Margins m = margin(tf({4}, {1, 6, 11, 6}));
  EXPECT_NEAR(m.gain_margin, 15.0, 1e-9 * 15.0);
  EXPECT_NEAR(m.gain_margin_dB, 20.0 * std::log10(15.0), 1e-8);
  EXPECT_NEAR(m.phase_crossover_rad_s, std::sqrt(11.0), 1e-9 * std::sqrt(11.0));
  EXPECT_TRUE(std::isinf(m.phase_margin_deg) && m.phase_margin_deg > 0);
  EXPECT_TRUE(std::isnan(m.gain_crossover_rad_s));
}

TEST(Margin, ThirdOrderLagBothMargins) {
  // L(s) = 20/((s+1)(s+2)(s+3)): GM = 60/20 = 3 at ω = √11.
  // Gain crossover |den(jω)|² = 400: with x = ω², 36(1 − x)² + x(11 − x)² = 400, i.e.
  // x³ + 14x² + 49x − 364 = 0 (one positive root, between 3 and 4); solved here by Newton.
  double x = 3.5;
  for (int i = 0; i < 50; ++i) x -= (((x + 14) * x + 49) * x - 364) / ((3 * x + 28) * x + 49);
  const double wc = std::sqrt(x);
  // PM = 180° − (atan ω + atan ω/2 + atan ω/3) at ω = wc.
  const double pm = 180.0 - (std::atan(wc) + std::atan(wc / 2) + std::atan(wc / 3)) * kDeg;
  const Margins m = margin(tf({20}, {1, 6, 11, 6}));
  EXPECT_NEAR(m.gain_margin, 3.0, 1e-9 * 3.0);
  EXPECT_NEAR(m.phase_crossover_rad_s, std::sqrt(11.0), 1e-9);
  EXPECT_NEAR(m.gain_crossover_rad_s, wc, 1e-9 * wc);
  EXPECT_NEAR(m.phase_margin_deg, pm, 1e-7);
  // The state-space path gives the same margins.
  StateSpace s;
  s.A = Matrix(3, 3);
  s.A << -1, 1, 0, 0, -2, 1, 0, 0, -3;  // cascade of 1/(s+1), 1/(s+2), 1/(s+3)
  s.B = Matrix(3, 1);
  s.B << 0, 0, 20;
  s.C = Matrix(1, 3);
  s.C << 1, 0, 0;
  s.D = Matrix::Zero(1, 1);
  const Margins ms = margin(s);
  EXPECT_NEAR(ms.gain_margin, 3.0, 1e-8);
  EXPECT_NEAR(ms.phase_margin_deg, pm, 1e-6);
}

TEST(Margin, NoPhaseCrossover) {
  // L(s) = 1/(s(s + 1)): the phase −90° − atan ω tends to −180° but never reaches it, GM = inf.
  // |L| = 1 at ω²(ω² + 1) = 1, ω² = (√5 − 1)/2; PM = 90° − atan(ωc).
  const double wc = std::sqrt((std::sqrt(5.0) - 1.0) / 2.0);
  const Margins m = margin(tf({1}, {1, 1, 0}));
  EXPECT_TRUE(std::isinf(m.gain_margin) && m.gain_margin > 0);
  EXPECT_TRUE(std::isinf(m.gain_margin_dB));
  EXPECT_TRUE(std::isnan(m.phase_crossover_rad_s));
  EXPECT_NEAR(m.gain_crossover_rad_s, wc, 1e-9 * wc);
  EXPECT_NEAR(m.phase_margin_deg, 90.0 - std::atan(wc) * kDeg, 1e-7);  // ≈ 51.83°
  // A pure integrator with a large gain: L = 1e4/s crosses at ω = 1e4 with PM = 90°.
  const Margins mi = margin(tf({1e4}, {1, 0}));
  EXPECT_NEAR(mi.gain_crossover_rad_s, 1e4, 1e-5);
  EXPECT_NEAR(mi.phase_margin_deg, 90.0, 1e-9);
  EXPECT_TRUE(std::isinf(mi.gain_margin));
}

TEST(Margin, DiscreteIntegratorNyquistCrossover) {
  // L(z) = k/(z − 1), k = 0.5, dt = 0.1. With z = e^(jθ): z − 1 = 2j sin(θ/2) e^(jθ/2), so
  // ∠L = −90° − θ/2 and |L| = k/(2 sin(θ/2)). The phase reaches −180° only at Nyquist (θ = π),
  // where L(−1) = −k/2: GM = 2/k = 4. |L| = 1 at θc = 2 asin(k/2), PM = 90° − asin(k/2).
  const double k = 0.5, dt = 0.1;
  const Margins m = margin(tf({k}, {1, -1}, dt));
  EXPECT_NEAR(m.gain_margin, 4.0, 1e-9);
  EXPECT_NEAR(m.phase_crossover_rad_s, kPi / dt, 1e-9);
  const double thc = 2.0 * std::asin(k / 2.0);
  EXPECT_NEAR(m.gain_crossover_rad_s, thc / dt, 1e-9 * thc / dt);
  EXPECT_NEAR(m.phase_margin_deg, 90.0 - std::asin(k / 2.0) * kDeg, 1e-7);  // ≈ 75.52°
}

TEST(Margin, DiscreteIntegratorWithDelay) {
  // L(z) = k/(z(z − 1)), k = 0.5, dt = 0.01: ∠L = −90° − 3θ/2, |L| = k/(2 sin(θ/2)).
  // Phase crossover at θ = π/3 where |L| = k: GM = 1/k = 2 at ω = π/(3 dt).
  // (At Nyquist ∠L = −360° and L(−1) = k/2 > 0: not a crossover.)
  // Gain crossover at θc = 2 asin(k/2): PM = 90° − 3 asin(k/2) ≈ 46.57°.
  const double k = 0.5, dt = 0.01;
  const Margins m = margin(tf({k}, {1, -1, 0}, dt));
  EXPECT_NEAR(m.gain_margin, 2.0, 1e-9);
  EXPECT_NEAR(m.phase_crossover_rad_s, kPi / (3.0 * dt), 1e-9 * kPi / (3.0 * dt));
  const double thc = 2.0 * std::asin(k / 2.0);
  EXPECT_NEAR(m.gain_crossover_rad_s, thc / dt, 1e-9 * thc / dt);
  EXPECT_NEAR(m.phase_margin_deg, 90.0 - 3.0 * std::asin(k / 2.0) * kDeg, 1e-7);
}

TEST(Margin, LightlyDampedResonanceIsNotSteppedOver) {
  // L(s) = 0.5/(s² + 0.002 s + 1) (ζ = 0.001): the phase drops through −90° at ω = 1 with no
  // −180° crossing (GM = inf), but the resonant peak |L(j)| = 0.5/0.002 = 250 makes |L| cross 1
  // twice near ω = 1. At the crossovers ω² = 1 ∓ 0.5 (approximately, since the damping term is
  // tiny): below, L ≈ 0.5/(1 − ω²) = 1 at ω² = 0.5 with phase ≈ 0 (PM ≈ 180°); above,
  // ω² = 1.5 with phase ≈ −180° + small, so PM is small and positive:
  // ∠L = −atan2(0.002 ω, 1 − ω²) at ω = √1.5 → PM = 180° − that angle = atan(0.002√1.5/0.5).
  const Margins m = margin(tf({0.5}, {1, 0.002, 1}));
  EXPECT_TRUE(std::isinf(m.gain_margin));
  // Exact crossover: (1 − x)² + 4e-6 x = 0.25 with x = ω², larger root.
  const double b = -(2.0 - 4e-6), c = 0.75;
  const double x = (-b + std::sqrt(b * b - 4 * c)) / 2.0;
  const double w = std::sqrt(x);
  EXPECT_NEAR(m.gain_crossover_rad_s, w, 1e-9 * w);
  const double pm = 180.0 - std::atan2(0.002 * w, 1.0 - x) * kDeg;
  EXPECT_NEAR(m.phase_margin_deg, pm, 1e-6);
  EXPECT_GT(m.phase_margin_deg, 0.0);
  EXPECT_LT(m.phase_margin_deg, 1.0);
}

TEST(Margin, RequiresSiso) {
  StateSpace s{Matrix::Identity(2, 2) * -1.0, Matrix::Identity(2, 2), Matrix::Identity(2, 2),
               Matrix::Zero(2, 2)};
  expect_design_error([&] { margin(s); }, "SISO");
}

}  // namespace
