// Tests of c2d (zero-order hold and Tustin) for state space and transfer functions.
#include "maglev/control/discretize.h"

#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <string>

namespace {

using maglev::control::c2d;
using maglev::control::DesignError;
using maglev::control::Discretization;
using maglev::control::Matrix;
using maglev::control::StateSpace;
using maglev::control::TransferFunction;
using maglev::control::Vector;
using cd = std::complex<double>;

Vector vec(std::initializer_list<double> l) {
  Vector v(static_cast<Eigen::Index>(l.size()));
  Eigen::Index i = 0;
  for (double x : l) v(i++) = x;
  return v;
}

TransferFunction tf(std::initializer_list<double> num, std::initializer_list<double> den) {
  TransferFunction t;
  t.num = vec(num);
  t.den = vec(den);
  return t;
}

StateSpace ss(const Matrix& A, const Matrix& B, const Matrix& C, const Matrix& D) {
  StateSpace s;
  s.A = A;
  s.B = B;
  s.C = C;
  s.D = D;
  return s;
}

Matrix M1(double v) { return Matrix::Constant(1, 1, v); }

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

TEST(C2d, ZohFirstOrder) {
  // x' = −a x + u: Ad = e^(−aT), Bd = (1 − e^(−aT))/a.
  const double a = 3.0, T = 0.1;
  const StateSpace d = c2d(ss(M1(-a), M1(1.0), M1(2.0), M1(0.5)), T);
  EXPECT_NEAR(d.A(0, 0), std::exp(-a * T), 1e-15);
  EXPECT_NEAR(d.B(0, 0), (1.0 - std::exp(-a * T)) / a, 1e-15);
  EXPECT_EQ(d.C(0, 0), 2.0);
  EXPECT_EQ(d.D(0, 0), 0.5);
  EXPECT_EQ(d.dt, T);
}

TEST(C2d, ZohDoubleIntegrator) {
  // Singular A: Ad = [1 T; 0 1], Bd = [T²/2; T].
  Matrix A(2, 2);
  A << 0, 1, 0, 0;
  Matrix B(2, 1);
  B << 0, 1;
  const double T = 0.02;
  const StateSpace d = c2d(ss(A, B, Matrix::Identity(2, 2), Matrix::Zero(2, 1)), T);
  EXPECT_NEAR(d.A(0, 0), 1.0, 1e-15);
  EXPECT_NEAR(d.A(0, 1), T, 1e-15);
  EXPECT_NEAR(d.A(1, 0), 0.0, 1e-15);
  EXPECT_NEAR(d.A(1, 1), 1.0, 1e-15);
  EXPECT_NEAR(d.B(0, 0), T * T / 2.0, 1e-16);
  EXPECT_NEAR(d.B(1, 0), T, 1e-15);
}

TEST(C2d, ZohTransferFunctionFirstOrder) {
  // 1/(s + 1) with ZOH: (1 − e^(−T))/(z − e^(−T)).
  const double T = 0.05;
  const TransferFunction g = c2d(tf({1}, {1, 1}), T);
  const double e = std::exp(-T);
  ASSERT_EQ(g.num.size(), 2);
  EXPECT_NEAR(g.num(0), 0.0, 1e-15);
  EXPECT_NEAR(g.num(1), 1.0 - e, 1e-15);
  EXPECT_NEAR(g.den(0), 1.0, 1e-15);
  EXPECT_NEAR(g.den(1), -e, 1e-15);
  EXPECT_EQ(g.dt, T);
}

TEST(C2d, ZohKeepsDcGainOfStableSystem) {
  Matrix A(3, 3);
  A << -1, 2, 0, -2, -1, 0.5, 0, 0, -4;
  Matrix B(3, 1);
  B << 0, 1, 2;
  Matrix C(1, 3);
  C << 1, 0, 1;
  const StateSpace c = ss(A, B, C, M1(0.3));
  const StateSpace d = c2d(c, 0.01);
  // G(0) = −C A⁻¹ B + D,  Gd(1) = C (I − Ad)⁻¹ Bd + D.
  const double g0 = (-C * A.inverse() * B)(0, 0) + 0.3;
  const double g1 = (C * (Matrix::Identity(3, 3) - d.A).inverse() * d.B)(0, 0) + 0.3;
  EXPECT_NEAR(g1, g0, 1e-10 * std::abs(g0));
}

TEST(C2d, TustinFirstOrderHandFormula) {
  // 1/(s + 1), s = (2/T)(z − 1)/(z + 1): G(z) = T(z + 1)/((2 + T) z + (T − 2)).
  const double T = 0.1;
  const TransferFunction g = c2d(tf({1}, {1, 1}), T, Discretization::tustin);
  ASSERT_EQ(g.num.size(), 2);
  ASSERT_EQ(g.den.size(), 2);
  EXPECT_NEAR(g.num(0), T / (2 + T), 1e-15);
  EXPECT_NEAR(g.num(1), T / (2 + T), 1e-15);
  EXPECT_NEAR(g.den(0), 1.0, 1e-15);
  EXPECT_NEAR(g.den(1), (T - 2) / (T + 2), 1e-15);
  // The state-space matrices of the header, F = 1/(1 + T/2).
  const StateSpace d = c2d(ss(M1(-1.0), M1(1.0), M1(1.0), M1(0.0)), T, Discretization::tustin);
  const double F = 1.0 / (1.0 + T / 2.0);
  EXPECT_NEAR(d.A(0, 0), F * (1.0 - T / 2.0), 1e-15);
  EXPECT_NEAR(d.B(0, 0), F * std::sqrt(T), 1e-15);
  EXPECT_NEAR(d.C(0, 0), std::sqrt(T) * F, 1e-15);
  EXPECT_NEAR(d.D(0, 0), F * T / 2.0, 1e-15);
}

TEST(C2d, TustinLeadLag) {
  // C(s) = 18.8286 (s + 50.55)/(s + 100) at T = 1 ms.
  const double T = 1e-3;
  const TransferFunction c = tf({18.8286, 18.8286 * 50.55}, {1, 100});
  const TransferFunction d = c2d(c, T, Discretization::tustin);
  // DC gain: C(0) = 18.8286·50.55/100 and Cd(z = 1) = Σnum/Σden.
  const double dc_c = 18.8286 * 50.55 / 100.0;
  const double dc_d = d.num.sum() / d.den.sum();
  EXPECT_NEAR(dc_d, dc_c, 1e-10 * dc_c);
  // Tustin warps frequency: Cd(e^(jωT)) = C(j (2/T) tan(ωT/2)).
  for (double w : {10.0, 300.0, 2000.0}) {
    const cd z = std::polar(1.0, w * T);
    const cd s(0.0, 2.0 / T * std::tan(w * T / 2.0));
    EXPECT_LT(std::abs(d.evaluate(z) - c.evaluate(s)), 1e-10 * std::abs(c.evaluate(s)));
  }
  // Pole of (s + 100) maps to z = (1 − 100T/2)/(1 + 100T/2).
  EXPECT_NEAR(-d.den(1) / d.den(0), (1 - 0.05) / (1 + 0.05), 1e-14);
}

TEST(C2d, Errors) {
  const StateSpace c = ss(M1(-1.0), M1(1.0), M1(1.0), M1(0.0));
  expect_design_error([&] { c2d(c, 0.0); }, "Ts must be finite and > 0");
  expect_design_error([&] { c2d(c, -1.0); }, "Ts must be finite and > 0");
  expect_design_error([&] { c2d(c, std::nan("")); }, "Ts must be finite and > 0");
  StateSpace dsys = c;
  dsys.dt = 0.1;
  expect_design_error([&] { c2d(dsys, 0.1); }, "already discrete");
  // A pole at s = 2/Ts makes Tustin undefined.
  const double T = 0.1;
  expect_design_error([&] { c2d(ss(M1(2.0 / T), M1(1.0), M1(1.0), M1(0.0)), T,
                                Discretization::tustin); },
                      "2/Ts");
  TransferFunction td = tf({1}, {1, 1});
  td.dt = 0.1;
  expect_design_error([&] { c2d(td, 0.1); }, "already discrete");
}

}  // namespace
