// Tests of TransferFunction, ss2tf, tf2ss, roots and poly.
#include "maglev/control/transfer_function.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <string>
#include <vector>

namespace {

using maglev::control::ComplexVector;
using maglev::control::DesignError;
using maglev::control::Matrix;
using maglev::control::poly;
using maglev::control::roots;
using maglev::control::ss2tf;
using maglev::control::StateSpace;
using maglev::control::tf2ss;
using maglev::control::TransferFunction;
using maglev::control::Vector;
using cd = std::complex<double>;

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

std::vector<cd> sorted(const ComplexVector& v) {
  std::vector<cd> s(v.data(), v.data() + v.size());
  std::sort(s.begin(), s.end(), [](cd a, cd b) {
    if (std::abs(a.real() - b.real()) > 1e-9 * (1.0 + std::abs(a) + std::abs(b))) {
      return a.real() < b.real();
    }
    return a.imag() < b.imag();
  });
  return s;
}

// C (sI − A)⁻¹ B + D evaluated directly.
cd direct(const StateSpace& s, cd x, int in = 0, int out = 0) {
  const Eigen::Index n = s.A.rows();
  const Eigen::MatrixXcd M = x * Eigen::MatrixXcd::Identity(n, n) - s.A.cast<cd>();
  const Eigen::VectorXcd v = M.partialPivLu().solve(s.B.col(in).cast<cd>());
  return (s.C.row(out).cast<cd>() * v)(0) + s.D(out, in);
}

void expect_vec(const Vector& got, const Vector& want, double rel) {
  ASSERT_EQ(got.size(), want.size());
  const double scale = std::max(1.0, want.cwiseAbs().maxCoeff());
  for (Eigen::Index i = 0; i < got.size(); ++i) {
    EXPECT_NEAR(got(i), want(i), rel * scale) << "index " << i;
  }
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

TEST(TransferFunction, ValidateAndEvaluate) {
  const auto g = tf({1, 2}, {1, 4, 3});
  EXPECT_NO_THROW(g.validate());
  // G(j) = (2 + j)/(2 + 4j) = (2 + j)(2 − 4j)/20 = (8 − 6j)/20.
  const cd v = g.evaluate(cd(0, 1));
  EXPECT_NEAR(v.real(), 0.4, 1e-15);
  EXPECT_NEAR(v.imag(), -0.3, 1e-15);
  expect_design_error([] { tf({}, {1}).validate(); }, "num");
  expect_design_error([] { tf({1}, {}).validate(); }, "den");
  expect_design_error([] { tf({1}, {0, 1}).validate(); }, "leading");
  expect_design_error([] { tf({1, 0, 0}, {1, 1}).validate(); }, "improper");
  expect_design_error([] { tf({1, std::nan("")}, {1, 1}).validate(); }, "num");
  expect_design_error([] { tf({1}, {1, 1}, -0.1).validate(); }, "dt");
  // Leading zeros in num do not count toward its degree.
  EXPECT_NO_THROW(tf({0, 0, 1, 2}, {1, 3, 2}).validate());
}

TEST(TransferFunction, Tf2ssCanonicalForm) {
  // (2s² + 3s + 4)/(s³ + 6s² + 11s + 6): A = [−6 −11 −6; 1 0 0; 0 1 0], B = e1, C = [2 3 4].
  const StateSpace s = tf2ss(tf({2, 3, 4}, {1, 6, 11, 6}));
  Matrix A(3, 3);
  A << -6, -11, -6, 1, 0, 0, 0, 1, 0;
  EXPECT_EQ((s.A - A).norm(), 0.0);
  EXPECT_EQ((s.B - (Matrix(3, 1) << 1, 0, 0).finished()).norm(), 0.0);
  EXPECT_EQ((s.C - (Matrix(1, 3) << 2, 3, 4).finished()).norm(), 0.0);
  EXPECT_EQ(s.D(0, 0), 0.0);
  // Biproper and non-monic: (4s + 2)/(2s + 8) = 2 + (−7)/(s + 4).
  const StateSpace b = tf2ss(tf({4, 2}, {2, 8}));
  EXPECT_EQ(b.A(0, 0), -4.0);
  EXPECT_EQ(b.C(0, 0), -7.0);
  EXPECT_EQ(b.D(0, 0), 2.0);
  // Degree 0: no states, only D.
  const StateSpace k = tf2ss(tf({3}, {2}));
  EXPECT_EQ(k.states(), 0);
  EXPECT_EQ(k.D(0, 0), 1.5);
  EXPECT_EQ(tf2ss(tf({1}, {1, 1}, 0.01)).dt, 0.01);
}

TEST(TransferFunction, RoundTrip) {
  const auto g = tf({2, 3, 4}, {1, 6, 11, 6});
  const auto back = ss2tf(tf2ss(g));
  expect_vec(back.num, vec({0, 2, 3, 4}), 1e-12);  // leading zero kept: same length as den
  expect_vec(back.den, vec({1, 6, 11, 6}), 1e-12);
  // Non-monic biproper tf comes back normalized.
  const auto h = ss2tf(tf2ss(tf({4, 2, 1}, {2, 3, 5})));
  expect_vec(h.num, vec({2, 1, 0.5}), 1e-12);
  expect_vec(h.den, vec({1, 1.5, 2.5}), 1e-12);
}

TEST(TransferFunction, Ss2tfOfCaucaLowcostLinearization) {
  // cauca-lowcost (seed 000) linearized at y = 5 mm, i = 0.235 A, x = (y, v, i):
  //   v' = g − (β/m) v − c i²/(m y²):   ∂/∂y = 2g/y, ∂/∂v = −β/m, ∂/∂i = −2g/i
  //   i' = (G(u) − R i − 2c v i/y²)/L(y), L = L1 + 2c/y: ∂/∂v = −2c i/(y² L), ∂/∂i = −R/L,
  //   ∂/∂u = Ga/L (∂/∂y vanishes at v = 0 and G(u) = R i).
  const double m = 0.0282, g = 9.81, beta = 3.749e-6, L1 = 0.456, R = 11.3, c = 1.2523e-4,
               Ga = 11.78, y = 0.005, i = 0.235;
  const double L = L1 + 2 * c / y;
  StateSpace s;
  s.A = Matrix(3, 3);
  s.A << 0, 1, 0,                             //
      2 * g / y, -beta / m, -2 * g / i,       //
      0, -2 * c * i / (y * y * L), -R / L;
  s.B = Matrix(3, 1);
  s.B << 0, 0, Ga / L;
  s.C = Matrix(1, 3);
  s.C << 1, 0, 0;
  s.D = Matrix::Zero(1, 1);
  const auto t = ss2tf(s);
  ASSERT_EQ(t.num.size(), 4);
  ASSERT_EQ(t.den.size(), 4);
  EXPECT_EQ(t.num(0), 0.0);
  for (cd x : {cd(0, 1), cd(10, 5), cd(-3, 100), cd(0, 2000), cd(60, 0)}) {
    const cd want = direct(s, x);
    EXPECT_LT(std::abs(t.evaluate(x) - want), 1e-10 * std::abs(want)) << "s = " << x;
  }
  // Known structure: num = b0 (a constant, relative degree 3), b0 = −(2g/i)(Ga/L).
  EXPECT_NEAR(t.num(1), 0.0, 1e-9 * std::abs(t.num(3)));
  EXPECT_NEAR(t.num(2), 0.0, 1e-9 * std::abs(t.num(3)));
  EXPECT_NEAR(t.num(3), -(2 * g / i) * (Ga / L), 1e-10 * std::abs(t.num(3)));
}

TEST(TransferFunction, Ss2tfChannelsAndScaling) {
  // 2×2 system: channels are picked by (input, output); a tiny B does not lose digits.
  StateSpace s;
  s.A = Matrix(2, 2);
  s.A << -1, 2, -3, -4;
  s.B = Matrix(2, 2);
  s.B << 1, 0, 0.5, 1e-9;
  s.C = Matrix(2, 2);
  s.C << 1, 1, 0, 2;
  s.D = Matrix(2, 2);
  s.D << 0, 0.1, 0, 0;
  for (int in = 0; in < 2; ++in) {
    for (int out = 0; out < 2; ++out) {
      const auto t = ss2tf(s, in, out);
      for (cd x : {cd(0, 0.5), cd(2, -3)}) {
        const cd want = direct(s, x, in, out);
        EXPECT_LT(std::abs(t.evaluate(x) - want), 1e-10 * std::abs(want))
            << in << "," << out << " at " << x;
      }
    }
  }
  expect_design_error([&] { ss2tf(s, 2, 0); }, "input index");
  expect_design_error([&] { ss2tf(s, 0, -1); }, "output index");
}

TEST(TransferFunction, RootsAndPoly) {
  // (s + 1)(s − 4)(s² + 4s + 13) = (s² − 3s − 4)(s² + 4s + 13) = s⁴ + s³ − 3s² − 55s − 52.
  const ComplexVector r = (ComplexVector(4) << cd(-1, 0), cd(-2, 3), cd(4, 0), cd(-2, -3))
                              .finished();
  const Vector p = poly(r);
  expect_vec(p, vec({1, 1, -3, -55, -52}), 1e-14);
  const auto back = sorted(roots(p));
  const auto want = sorted(r);
  ASSERT_EQ(back.size(), 4u);
  for (std::size_t i = 0; i < 4; ++i) EXPECT_LT(std::abs(back[i] - want[i]), 1e-12) << i;
  // Leading zeros dropped, trailing zeros are exact zero roots, constants have none.
  const auto r2 = sorted(roots(vec({0, 0, 1, -3, 2})));
  ASSERT_EQ(r2.size(), 2u);
  EXPECT_NEAR(r2[0].real(), 1.0, 1e-14);
  EXPECT_NEAR(r2[1].real(), 2.0, 1e-14);
  const ComplexVector r3 = roots(vec({2, -2, 0, 0}));
  ASSERT_EQ(r3.size(), 3);
  int zeros = 0;
  for (int i = 0; i < 3; ++i) zeros += (r3(i) == cd(0, 0)) ? 1 : 0;
  EXPECT_EQ(zeros, 2);
  EXPECT_EQ(roots(vec({5})).size(), 0);
  EXPECT_EQ(roots(vec({0, 0})).size(), 0);
  EXPECT_EQ(poly(ComplexVector(0)).size(), 1);
  expect_design_error([] { poly((ComplexVector(1) << cd(1, 1)).finished()); }, "conjugation");
}

}  // namespace
