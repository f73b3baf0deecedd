// Tests of ctrb, obsv, matrix_rank, is_controllable, is_observable, poles and zeros.
#include "maglev/control/analysis.h"

#include "maglev/control/transfer_function.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <string>
#include <vector>

namespace {

using maglev::control::ComplexVector;
using maglev::control::ctrb;
using maglev::control::DesignError;
using maglev::control::is_controllable;
using maglev::control::is_observable;
using maglev::control::Matrix;
using maglev::control::matrix_rank;
using maglev::control::obsv;
using maglev::control::poles;
using maglev::control::StateSpace;
using maglev::control::TransferFunction;
using maglev::control::Vector;
using maglev::control::zeros;
using cd = std::complex<double>;

Vector vec(std::initializer_list<double> l) {
  Vector v(static_cast<Eigen::Index>(l.size()));
  Eigen::Index i = 0;
  for (double x : l) v(i++) = x;
  return v;
}

StateSpace from_tf(std::initializer_list<double> num, std::initializer_list<double> den) {
  TransferFunction tf;
  tf.num = vec(num);
  tf.den = vec(den);
  return maglev::control::tf2ss(tf);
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

TEST(Analysis, CtrbObsvOfDoubleIntegrator) {
  Matrix A(2, 2);
  A << 0, 1, 0, 0;
  Matrix B(2, 1);
  B << 0, 1;
  Matrix C(1, 2);
  C << 1, 0;
  Matrix Wc(2, 2);
  Wc << 0, 1, 1, 0;  // [B, AB]
  EXPECT_EQ((ctrb(A, B) - Wc).norm(), 0.0);
  EXPECT_EQ((obsv(A, C) - Matrix::Identity(2, 2)).norm(), 0.0);  // [C; CA]
  EXPECT_TRUE(is_controllable(A, B));
  EXPECT_TRUE(is_observable(A, C));
  Matrix Cv(1, 2);
  Cv << 0, 1;  // velocity only: position unobservable
  EXPECT_FALSE(is_observable(A, Cv));
  Matrix Bp(2, 1);
  Bp << 1, 0;  // force on position only: uncontrollable
  EXPECT_FALSE(is_controllable(A, Bp));
}

TEST(Analysis, CtrbShapesMultiInput) {
  Matrix A(3, 3);
  A << 1, 2, 0, 0, 3, 1, 1, 0, 2;
  Matrix B(3, 2);
  B << 1, 0, 0, 1, 1, 1;
  const Matrix W = ctrb(A, B);
  ASSERT_EQ(W.rows(), 3);
  ASSERT_EQ(W.cols(), 6);
  EXPECT_EQ((W.middleCols(2, 2) - A * B).norm(), 0.0);
  EXPECT_EQ((W.middleCols(4, 2) - A * A * B).norm(), 0.0);
  const Matrix O = obsv(A, B.transpose());
  ASSERT_EQ(O.rows(), 6);
  EXPECT_EQ((O.middleRows(4, 2) - B.transpose() * A * A).norm(), 0.0);
  EXPECT_THROW(ctrb(A, Matrix::Ones(2, 1)), DesignError);
  EXPECT_THROW(obsv(A, Matrix::Ones(1, 2)), DesignError);
  EXPECT_THROW(ctrb(Matrix::Ones(2, 3), B), DesignError);
}

TEST(Analysis, MatrixRank) {
  Matrix M(3, 3);
  M << 1, 2, 3, 2, 4, 6, 1, 0, 1;  // row 2 = 2·row 1
  EXPECT_EQ(matrix_rank(M), 2);
  EXPECT_EQ(matrix_rank(Matrix::Identity(4, 4)), 4);
  EXPECT_EQ(matrix_rank(Matrix::Zero(3, 2)), 0);
  EXPECT_EQ(matrix_rank(Matrix(0, 0)), 0);
  EXPECT_EQ(matrix_rank(Matrix::Ones(2, 5)), 1);
  Matrix Near = Matrix::Identity(3, 3);
  Near(2, 2) = 1e-20;  // below numpy's tolerance 3·1·eps
  EXPECT_EQ(matrix_rank(Near), 2);
  Near(2, 2) = 1e-12;  // above it
  EXPECT_EQ(matrix_rank(Near), 3);
}

TEST(Analysis, PolesSorted) {
  // Block diagonal: 0.5, −3, and the pair −1 ± 2j from [−1 2; −2 −1].
  Matrix A = Matrix::Zero(4, 4);
  A(0, 0) = 0.5;
  A(1, 1) = -3.0;
  A.block(2, 2, 2, 2) << -1, 2, -2, -1;
  StateSpace sys{A, Matrix::Ones(4, 1), Matrix::Ones(1, 4), Matrix::Zero(1, 1)};
  const ComplexVector p = poles(sys);
  ASSERT_EQ(p.size(), 4);
  const cd want[] = {{-3, 0}, {-1, -2}, {-1, 2}, {0.5, 0}};
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(p(i).real(), want[i].real(), 1e-12) << i;
    EXPECT_NEAR(p(i).imag(), want[i].imag(), 1e-12) << i;
  }
}

TEST(Analysis, ZerosOfKnownTransferFunctions) {
  // (s + 2)/((s + 1)(s + 3)) = (s + 2)/(s² + 4s + 3): one zero at −2.
  {
    const ComplexVector z = zeros(from_tf({1, 2}, {1, 4, 3}));
    ASSERT_EQ(z.size(), 1);
    EXPECT_NEAR(z(0).real(), -2.0, 1e-12);
    EXPECT_EQ(z(0).imag(), 0.0);
  }
  // Relative degree 2 with a right-half-plane zero: (s + 2)(s − 5) / ((s+1)(s+3)(s+4)(s+6)).
  // den = (s² + 4s + 3)(s² + 10s + 24) = s⁴ + 14s³ + 67s² + 126s + 72; num = s² − 3s − 10.
  {
    const auto z = sorted(zeros(from_tf({1, -3, -10}, {1, 14, 67, 126, 72})));
    ASSERT_EQ(z.size(), 2u);
    EXPECT_NEAR(z[0].real(), -2.0, 1e-10);
    EXPECT_NEAR(z[1].real(), 5.0, 1e-10);
  }
  // Biproper (D ≠ 0): (2s² + 3s + 1)/(s² + 5s + 6) has zeros −1 and −1/2.
  {
    const auto z = sorted(zeros(from_tf({2, 3, 1}, {1, 5, 6})));
    ASSERT_EQ(z.size(), 2u);
    EXPECT_NEAR(z[0].real(), -1.0, 1e-12);
    EXPECT_NEAR(z[1].real(), -0.5, 1e-12);
  }
  // A complex pair and a zero at the origin: s(s² + 2s + 5)/(s+1)⁴ → 0, −1 ± 2j.
  {
    const auto z = sorted(zeros(from_tf({1, 2, 5, 0}, {1, 4, 6, 4, 1})));
    ASSERT_EQ(z.size(), 3u);
    EXPECT_NEAR(std::abs(z[0] - cd(-1, -2)), 0.0, 1e-10);
    EXPECT_NEAR(std::abs(z[1] - cd(-1, 2)), 0.0, 1e-10);
    EXPECT_NEAR(std::abs(z[2]), 0.0, 1e-10);
  }
}

TEST(Analysis, ZerosOfMaglevHaveNone) {
  // The Quanser plant from voltage to gap has relative degree 3: no finite zeros. A QZ run on
  // the Rosenbrock pencil would report spurious large ones; the structured deflation must not.
  const double R = 9.72, Lc = 0.41, m = 0.068, Km = 8.5e-5, g = 9.79, Z = 0.009;
  const double k = std::sqrt(2.0 * Km * g / m) / Z;
  Matrix A(3, 3);
  A << 0, 0, 1, 0, -R / Lc, 0, 2 * g / Z, -k, 0;
  Matrix B(3, 1);
  B << 0, 1 / Lc, 0;
  Matrix C(1, 3);
  C << 1, 0, 0;
  const StateSpace sys{A, B, C, Matrix::Zero(1, 1)};
  EXPECT_EQ(zeros(sys).size(), 0);
  // Measuring the velocity instead gives one zero at s = 0 (v = s·z̄).
  Matrix Cv(1, 3);
  Cv << 0, 0, 1;
  const ComplexVector zv = zeros(StateSpace{A, B, Cv, Matrix::Zero(1, 1)});
  ASSERT_EQ(zv.size(), 1);
  EXPECT_NEAR(std::abs(zv(0)), 0.0, 1e-9);
}

TEST(Analysis, ZerosMatchNumeratorRootsOfGeneralRealization) {
  // A non-canonical 4-state SISO realization; its zeros must be the roots of the ss2tf numerator.
  Matrix A(4, 4);
  A << -1.0, 0.4, 0.0, 0.3,  //
      0.2, -2.0, 1.0, 0.0,   //
      0.0, -0.5, -0.3, 0.8,  //
      0.6, 0.0, -0.2, -1.5;
  Matrix B(4, 1);
  B << 1.0, 0.5, -0.2, 0.3;
  Matrix C(1, 4);
  C << 0.4, -1.0, 0.7, 0.2;
  const StateSpace sys{A, B, C, Matrix::Zero(1, 1)};
  const auto z = sorted(zeros(sys));
  const auto r = sorted(maglev::control::roots(maglev::control::ss2tf(sys).num));
  ASSERT_EQ(z.size(), r.size());
  ASSERT_EQ(z.size(), 3u);  // C B = 0.4 − 0.5 − 0.14 + 0.06 ≠ 0: relative degree 1
  for (std::size_t i = 0; i < z.size(); ++i) {
    EXPECT_LT(std::abs(z[i] - r[i]), 1e-8 * (1.0 + std::abs(r[i]))) << i;
    // And each zero makes the system matrix singular: |G(z)| = 0.
    const Eigen::MatrixXcd sI = z[i] * Eigen::MatrixXcd::Identity(4, 4);
    const Eigen::MatrixXcd inv = (sI - A.cast<cd>()).inverse();
    const cd g = (C.cast<cd>() * inv * B.cast<cd>())(0, 0);
    EXPECT_LT(std::abs(g), 1e-9);
  }
}

TEST(Analysis, ZerosRequireSiso) {
  const StateSpace mimo{Matrix::Identity(2, 2), Matrix::Identity(2, 2), Matrix::Identity(2, 2),
                        Matrix::Zero(2, 2)};
  EXPECT_THROW(zeros(mimo), DesignError);
  try {
    zeros(mimo);
  } catch (const DesignError& e) {
    EXPECT_NE(std::string(e.what()).find("SISO"), std::string::npos);
  }
}

}  // namespace
