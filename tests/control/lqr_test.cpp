// Tests of lqr, dlqr, care, dare, lyap and dlyap against analytic answers, Riccati residuals
// and independent (Kronecker-product) solutions.
#include "maglev/control/lqr.h"

#include <gtest/gtest.h>

#include <unsupported/Eigen/KroneckerProduct>

#include <cmath>
#include <string>

namespace {

using maglev::control::care;
using maglev::control::dare;
using maglev::control::DesignError;
using maglev::control::dlqr;
using maglev::control::dlyap;
using maglev::control::lqr;
using maglev::control::lyap;
using maglev::control::Matrix;
using maglev::control::Vector;

Matrix M1(double v) { return Matrix::Constant(1, 1, v); }

// Relative CARE residual ‖AᵀS + SA − (SB + N)R⁻¹(BᵀS + Nᵀ) + Q‖ / (‖Q‖ + ‖(SB+N)R⁻¹(BᵀS+Nᵀ)‖).
double care_rel_residual(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
                         const Matrix& S, const Matrix& N) {
  const Matrix SBN = S * B + N;
  const Matrix T = SBN * R.inverse() * SBN.transpose();
  const Matrix res = A.transpose() * S + S * A - T + Q;
  return res.norm() / (Q.norm() + T.norm());
}

// Relative DARE residual ‖AᵀSA − (AᵀSB + N)(R + BᵀSB)⁻¹(BᵀSA + Nᵀ) + Q − S‖ / (‖Q‖ + ‖AᵀSA‖).
double dare_rel_residual(const Matrix& A, const Matrix& B, const Matrix& Q, const Matrix& R,
                         const Matrix& S, const Matrix& N) {
  const Matrix ASBN = A.transpose() * S * B + N;
  const Matrix res = A.transpose() * S * A -
                     ASBN * (R + B.transpose() * S * B).inverse() * ASBN.transpose() + Q - S;
  return res.norm() / (Q.norm() + (A.transpose() * S * A).norm());
}

// The Quanser maglev CORi design problem, state ξa = (z̄, ī, v, x_i).
struct Quanser {
  double R = 9.72, Lc = 0.41, m = 0.068, Km = 8.5e-5, g = 9.79, Z = 0.009;
  double k = std::sqrt(2.0 * Km * g / m) / Z;
  Matrix A, B, Q, Rw;
  Quanser() {
    A = Matrix(4, 4);
    A << 0, 0, 1, 0,           //
        0, -R / Lc, 0, 0,      //
        2 * g / Z, -k, 0, 0,   //
        -1, 0, 0, 0;
    B = Matrix(4, 1);
    B << 0, 1 / Lc, 0, 0;
    Q = Vector((Vector(4) << 100, 1, 1, 1000).finished()).asDiagonal();
    Rw = M1(1.0);
  }
};

// Random-but-fixed 4-state, 2-input problem (numbers drawn once and frozen here).
Matrix rand_A() {
  Matrix A(4, 4);
  A << 0.32, -1.17, 0.85, 0.04,   //
      1.41, 0.27, -0.63, 0.95,    //
      -0.58, 0.74, 0.12, -1.36,   //
      0.21, -0.44, 1.08, 0.53;
  return A;
}
Matrix rand_B() {
  Matrix B(4, 2);
  B << 0.7, -0.2,  //
      0.1, 1.3,    //
      -0.9, 0.4,   //
      0.5, 0.6;
  return B;
}
Matrix rand_Q() {
  Matrix W(4, 4);
  W << 1.2, 0.3, -0.5, 0.1,  //
      0.0, 0.9, 0.2, -0.4,   //
      0.4, -0.1, 1.1, 0.6,   //
      -0.3, 0.2, 0.0, 0.8;
  return W.transpose() * W;
}
Matrix rand_R() {
  Matrix R(2, 2);
  R << 2.0, 0.3, 0.3, 0.5;
  return R;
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

// ---- continuous LQR --------------------------------------------------------------------

TEST(Lqr, ScalarAnalytic) {
  // x' = a x + b u, J = ∫ q x² + r u²:  S = (a + sqrt(a² + b² q/r)) r / b²,  K = b S / r,
  // closed loop a − bK = −sqrt(a² + b² q/r).
  for (double a : {2.0, -1.5, 0.0}) {
    const double b = 3.0, q = 5.0, r = 7.0;
    const double root = std::sqrt(a * a + b * b * q / r);
    const double S = (a + root) * r / (b * b);
    const auto res = lqr(M1(a), M1(b), M1(q), M1(r));
    EXPECT_NEAR(res.S(0, 0), S, 1e-12 * S) << "a = " << a;
    EXPECT_NEAR(res.K(0, 0), b * S / r, 1e-12 * b * S / r);
    EXPECT_NEAR(res.closed_loop_poles(0).real(), -root, 1e-12 * root);
    EXPECT_EQ(res.closed_loop_poles(0).imag(), 0.0);
  }
}

TEST(Lqr, DoubleIntegrator) {
  // A = [0 1; 0 0], B = [0; 1], Q = I, R = 1: S = [√3 1; 1 √3], K = [1 √3].
  Matrix A(2, 2);
  A << 0, 1, 0, 0;
  Matrix B(2, 1);
  B << 0, 1;
  const auto res = lqr(A, B, Matrix::Identity(2, 2), M1(1.0));
  const double s3 = std::sqrt(3.0);
  EXPECT_NEAR(res.K(0, 0), 1.0, 1e-12);
  EXPECT_NEAR(res.K(0, 1), s3, 1e-12);
  EXPECT_NEAR(res.S(0, 0), s3, 1e-12);
  EXPECT_NEAR(res.S(0, 1), 1.0, 1e-12);
  EXPECT_NEAR(res.S(1, 0), 1.0, 1e-12);
  EXPECT_NEAR(res.S(1, 1), s3, 1e-12);
  // Closed loop s² + √3 s + 1: poles −√3/2 ± j/2.
  for (int i = 0; i < 2; ++i) {
    EXPECT_NEAR(res.closed_loop_poles(i).real(), -s3 / 2.0, 1e-12);
    EXPECT_NEAR(std::abs(res.closed_loop_poles(i).imag()), 0.5, 1e-12);
  }
  // care() returns the same S.
  EXPECT_LT((care(A, B, Matrix::Identity(2, 2), M1(1.0)) - res.S).norm(), 1e-12);
}

TEST(Lqr, StabilizableWithUncontrollableStableMode) {
  // A = diag(−1, 1), B = [0; 1], Q = I, R = 1: the first mode is uncontrollable but stable.
  // Decoupled: S₁₁ solves −2 S₁₁ + 1 = 0 ⇒ 1/2; S₂₂ = 1 + √2 (scalar formula), S₁₂ = 0
  // (the (1,2) entry obeys (−1 + 1 − S₂₂) S₁₂ = 0); K = [0, 1 + √2]; poles −1, −√2.
  Matrix A(2, 2);
  A << -1, 0, 0, 1;
  Matrix B(2, 1);
  B << 0, 1;
  const auto r = lqr(A, B, Matrix::Identity(2, 2), M1(1.0));
  EXPECT_NEAR(r.S(0, 0), 0.5, 1e-12);
  EXPECT_NEAR(r.S(1, 1), 1.0 + std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(r.S(0, 1), 0.0, 1e-12);
  EXPECT_NEAR(r.K(0, 0), 0.0, 1e-12);
  EXPECT_NEAR(r.K(0, 1), 1.0 + std::sqrt(2.0), 1e-12);
  const double p0 = std::min(r.closed_loop_poles(0).real(), r.closed_loop_poles(1).real());
  const double p1 = std::max(r.closed_loop_poles(0).real(), r.closed_loop_poles(1).real());
  EXPECT_NEAR(p0, -std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(p1, -1.0, 1e-12);
}

TEST(Lqr, RandomFourStateResidual) {
  const Matrix A = rand_A(), B = rand_B(), Q = rand_Q(), R = rand_R();
  const auto res = lqr(A, B, Q, R);
  const Matrix N0 = Matrix::Zero(4, 2);
  EXPECT_LT(care_rel_residual(A, B, Q, R, res.S, N0), 1e-9);
  EXPECT_LT((res.S - res.S.transpose()).norm(), 1e-12 * res.S.norm());
  // S is positive semi-definite and K = R⁻¹ Bᵀ S.
  Eigen::SelfAdjointEigenSolver<Matrix> es(res.S);
  EXPECT_GT(es.eigenvalues().minCoeff(), -1e-10 * res.S.norm());
  EXPECT_LT((res.K - R.inverse() * B.transpose() * res.S).norm(), 1e-10 * res.K.norm());
  ASSERT_EQ(res.closed_loop_poles.size(), 4);
  for (int i = 0; i < 4; ++i) EXPECT_LT(res.closed_loop_poles(i).real(), 0.0);
  // The poles returned are those of A − B K.
  Eigen::EigenSolver<Matrix> cl(A - B * res.K);
  for (int i = 0; i < 4; ++i) {
    double best = 1e300;
    for (int j = 0; j < 4; ++j) {
      best = std::min(best, std::abs(cl.eigenvalues()(j) - res.closed_loop_poles(i)));
    }
    EXPECT_LT(best, 1e-10);
  }
}

TEST(Lqr, QuanserCoriProblem) {
  const Quanser q;
  const auto res = lqr(q.A, q.B, q.Q, q.Rw);
  EXPECT_LT(care_rel_residual(q.A, q.B, q.Q, q.Rw, res.S, Matrix::Zero(4, 1)), 1e-9);
  ASSERT_EQ(res.K.rows(), 1);
  ASSERT_EQ(res.K.cols(), 4);
  int slow = 0;
  for (int i = 0; i < 4; ++i) {
    EXPECT_LT(res.closed_loop_poles(i).real(), 0.0);
    if (std::abs(res.closed_loop_poles(i)) < 0.1) ++slow;
  }
  // One very slow pole (about −0.026 rad/s) from the integral state.
  EXPECT_EQ(slow, 1);
  // Analytic check of the integral gain: the return-difference identity
  //   |1 + K(jωI − A)⁻¹B|² = 1 + (1/R) Bᵀ(−jωI − Aᵀ)⁻¹ Q (jωI − A)⁻¹ B
  // has, as ω → 0, only the integral channel G₄ = −G_z̄/s with a pole at s = 0 (the other
  // eigenvalues of A are −R/Lc and ±√(2g/Z)); comparing the 1/ω² terms gives K₄² = Q₄₄/R = 1000.
  EXPECT_NEAR(std::abs(res.K(0, 3)), std::sqrt(1000.0), 1e-8 * std::sqrt(1000.0));
}

TEST(Lqr, CrossTermMatchesTransformedProblem) {
  const Matrix A = rand_A(), B = rand_B(), R = rand_R();
  Matrix N(4, 2);
  N << 0.1, -0.05, 0.02, 0.08, -0.03, 0.04, 0.06, -0.01;
  const Matrix Q = rand_Q() + N * R.inverse() * N.transpose();  // keeps Q − N R⁻¹ Nᵀ ⪰ 0
  const auto with_n = lqr(A, B, Q, R, N);
  const Matrix Rinv = R.inverse();
  const auto plain = lqr(A - B * Rinv * N.transpose(), B, Q - N * Rinv * N.transpose(), R);
  EXPECT_LT((with_n.S - plain.S).norm(), 1e-9 * plain.S.norm());
  EXPECT_LT((with_n.K - (plain.K + Rinv * N.transpose())).norm(), 1e-9 * with_n.K.norm());
  EXPECT_LT(care_rel_residual(A, B, Q, R, with_n.S, N), 1e-9);
  for (int i = 0; i < 4; ++i) EXPECT_LT(with_n.closed_loop_poles(i).real(), 0.0);
}

TEST(Lqr, Errors) {
  Matrix A(2, 2);
  A << 0, 1, 0, 0;
  Matrix B(2, 1);
  B << 0, 1;
  const Matrix I2 = Matrix::Identity(2, 2);
  expect_design_error([&] { lqr(A, B, I2, M1(0.0)); }, "R must be positive definite");
  expect_design_error([&] { lqr(A, B, I2, M1(-1.0)); }, "R must be positive definite");
  // Uncontrollable unstable mode: A = diag(1, −1), B = [0; 1].
  Matrix Au(2, 2);
  Au << 1, 0, 0, -1;
  expect_design_error([&] { lqr(Au, B, I2, M1(1.0)); }, "not stabilizable");
  // Sizes.
  expect_design_error([&] { lqr(A, B, Matrix::Identity(3, 3), M1(1.0)); }, "Q must be 2x2");
  expect_design_error([&] { lqr(A, Matrix::Ones(3, 1), I2, M1(1.0)); }, "B must have 2 rows");
  expect_design_error([&] { lqr(A, B, I2, Matrix::Identity(2, 2)); }, "R must be 1x1");
  expect_design_error([&] { lqr(A, B, I2, M1(1.0), Matrix::Ones(2, 2)); }, "N must be 2x1");
  expect_design_error([&] { lqr(Matrix::Ones(2, 3), B, I2, M1(1.0)); }, "A must be square");
  // Symmetry, finiteness, definiteness of Q.
  Matrix Qn(2, 2);
  Qn << 1, 0.5, 0, 1;
  expect_design_error([&] { lqr(A, B, Qn, M1(1.0)); }, "Q must be symmetric");
  Matrix An = A;
  An(0, 0) = std::nan("");
  expect_design_error([&] { lqr(An, B, I2, M1(1.0)); }, "A has a non-finite entry");
  expect_design_error([&] { lqr(A, B, -I2, M1(1.0)); }, "positive semi-definite");
  expect_design_error([&] { lqr(A, B, I2, M1(1.0), Matrix::Constant(2, 1, 2.0)); },
                      "Q - N R^-1 N^T must be positive semi-definite");
  // Modes on the imaginary axis unobservable from Q: no stabilizing solution.
  expect_design_error([&] { lqr(A, B, Matrix::Zero(2, 2), M1(1.0)); }, "unobservable from Q");
  Matrix Aosc(2, 2);
  Aosc << 0, 1, -1, 0;
  expect_design_error([&] { care(Aosc, B, Matrix::Zero(2, 2), M1(1.0)); },
                      "unobservable from Q");
}

// ---- discrete LQR ------------------------------------------------------------------------

TEST(Dlqr, ScalarAnalytic) {
  // x[k+1] = a x + b u: S = a² S − a² b² S²/(r + b² S) + q, i.e.
  // b² S² + (r − a² r − q b²) S − q r = 0, positive root; K = a b S/(r + b² S).
  for (double a : {1.3, 0.5, 0.0, -2.0}) {
    const double b = 0.7, q = 2.0, r = 0.4;
    const double p = r - a * a * r - q * b * b;
    const double S = (-p + std::sqrt(p * p + 4.0 * b * b * q * r)) / (2.0 * b * b);
    const double K = a * b * S / (r + b * b * S);
    const auto res = dlqr(M1(a), M1(b), M1(q), M1(r));
    EXPECT_NEAR(res.S(0, 0), S, 1e-12 * S) << "a = " << a;
    EXPECT_NEAR(res.K(0, 0), K, 1e-12 * std::max(1.0, std::abs(K)));
    EXPECT_LT(std::abs(res.closed_loop_poles(0)), 1.0);
    EXPECT_NEAR(res.closed_loop_poles(0).real(), a - b * K, 1e-12);
  }
}

TEST(Dlqr, RandomFourStateResidual) {
  const Matrix A = rand_A(), B = rand_B(), Q = rand_Q(), R = rand_R();
  const auto res = dlqr(A, B, Q, R);
  EXPECT_LT(dare_rel_residual(A, B, Q, R, res.S, Matrix::Zero(4, 2)), 1e-9);
  for (int i = 0; i < 4; ++i) EXPECT_LT(std::abs(res.closed_loop_poles(i)), 1.0);
  const Matrix K = (R + B.transpose() * res.S * B).inverse() * B.transpose() * res.S * A;
  EXPECT_LT((res.K - K).norm(), 1e-10 * K.norm());
  EXPECT_LT((dare(A, B, Q, R) - res.S).norm(), 1e-12 * res.S.norm());
}

TEST(Dlqr, SingularA) {
  // A nilpotent (two zero eigenvalues): A⁻¹ does not exist, the doubling algorithm needs none.
  Matrix A(2, 2);
  A << 0, 1, 0, 0;
  Matrix B(2, 1);
  B << 0, 1;
  const auto res = dlqr(A, B, Matrix::Identity(2, 2), M1(1.0));
  EXPECT_LT(dare_rel_residual(A, B, Matrix::Identity(2, 2), M1(1.0), res.S, Matrix::Zero(2, 1)),
            1e-12);
  // By hand: for a diagonal S, Aᵀ S B = 0 (Aᵀ e₂ = 0), so the DARE reduces to
  // S = Aᵀ S A + Q = diag(1, s₁₁ + 1) = diag(1, 2) and K = 0 (A is already deadbeat).
  EXPECT_NEAR(res.S(0, 0), 1.0, 1e-12);
  EXPECT_NEAR(res.S(1, 1), 2.0, 1e-12);
  EXPECT_NEAR(res.S(0, 1), 0.0, 1e-12);
  EXPECT_NEAR(res.K.norm(), 0.0, 1e-12);
  for (int i = 0; i < 2; ++i) EXPECT_LT(std::abs(res.closed_loop_poles(i)), 1.0);

  // A with one zero and one unstable eigenvalue.
  Matrix A2(3, 3);
  A2 << 0, 0.3, 0, 0, 1.4, 0.2, 0, 0, 0.9;
  Matrix B2(3, 1);
  B2 << 0.5, 1.0, 0.2;
  const Matrix Q2 = Matrix::Identity(3, 3);
  const auto r2 = dlqr(A2, B2, Q2, M1(0.1));
  EXPECT_LT(dare_rel_residual(A2, B2, Q2, M1(0.1), r2.S, Matrix::Zero(3, 1)), 1e-9);
  for (int i = 0; i < 3; ++i) EXPECT_LT(std::abs(r2.closed_loop_poles(i)), 1.0);
}

TEST(Dlqr, CrossTermAndQuanserDiscretized) {
  const Matrix A = rand_A(), B = rand_B(), R = rand_R();
  Matrix N(4, 2);
  N << 0.1, -0.05, 0.02, 0.08, -0.03, 0.04, 0.06, -0.01;
  const Matrix Q = rand_Q() + N * R.inverse() * N.transpose();
  const auto with_n = dlqr(A, B, Q, R, N);
  EXPECT_LT(dare_rel_residual(A, B, Q, R, with_n.S, N), 1e-9);
  const Matrix Rinv = R.inverse();
  const auto plain = dlqr(A - B * Rinv * N.transpose(), B, Q - N * Rinv * N.transpose(), R);
  EXPECT_LT((with_n.S - plain.S).norm(), 1e-9 * plain.S.norm());

  // The Quanser problem discretized by forward Euler at 1 ms (a crude but valid discrete model
  // with a pole very close to z = 1): residual and stability.
  const Quanser q;
  const double T = 1e-3;
  const Matrix Ad = Matrix::Identity(4, 4) + T * q.A;
  const Matrix Bd = T * q.B;
  const auto rq = dlqr(Ad, Bd, q.Q * T, q.Rw * T);
  EXPECT_LT(dare_rel_residual(Ad, Bd, q.Q * T, q.Rw * T, rq.S, Matrix::Zero(4, 1)), 1e-9);
  for (int i = 0; i < 4; ++i) EXPECT_LT(std::abs(rq.closed_loop_poles(i)), 1.0);
}

TEST(Dlqr, Errors) {
  Matrix Au(2, 2);
  Au << 1.2, 0, 0, 0.5;
  Matrix B(2, 1);
  B << 0, 1;
  const Matrix I2 = Matrix::Identity(2, 2);
  expect_design_error([&] { dlqr(Au, B, I2, M1(1.0)); }, "not stabilizable");
  expect_design_error([&] { dlqr(Au, B, I2, M1(-2.0)); }, "R must be positive definite");
  expect_design_error([&] { dlqr(Au, B, I2, M1(1.0), Matrix::Ones(3, 1)); }, "N must be 2x1");
  // A unit-circle mode unobservable from Q (a pure discrete integrator, Q = 0).
  expect_design_error([&] { dare(M1(1.0), M1(1.0), M1(0.0), M1(1.0)); }, "unobservable from Q");
}

// ---- Lyapunov equations -----------------------------------------------------------------

// Independent solution of A X + X Aᵀ + Q = 0 via (I ⊗ A + A ⊗ I) vec X = −vec Q.
Matrix lyap_kron(const Matrix& A, const Matrix& Q) {
  const Eigen::Index n = A.rows();
  const Matrix I = Matrix::Identity(n, n);
  const Matrix K = Eigen::kroneckerProduct(I, A) + Eigen::kroneckerProduct(A, I);
  const Vector q = Eigen::Map<const Vector>(Q.data(), n * n);
  const Vector x = K.fullPivLu().solve(-q);
  return Eigen::Map<const Matrix>(x.data(), n, n);
}

// Independent solution of A X Aᵀ − X + Q = 0 via (A ⊗ A − I) vec X = −vec Q.
Matrix dlyap_kron(const Matrix& A, const Matrix& Q) {
  const Eigen::Index n = A.rows();
  const Matrix K = Eigen::kroneckerProduct(A, A) - Matrix::Identity(n * n, n * n);
  const Vector q = Eigen::Map<const Vector>(Q.data(), n * n);
  const Vector x = K.fullPivLu().solve(-q);
  return Eigen::Map<const Matrix>(x.data(), n, n);
}

TEST(Lyap, ContinuousResidualAndKronecker) {
  // Scalar: 2 a x + q = 0 ⇒ x = −q / (2a).
  EXPECT_NEAR(lyap(M1(-2.0), M1(3.0))(0, 0), 0.75, 1e-15);
  const Matrix A = rand_A() - 3.0 * Matrix::Identity(4, 4);
  const Matrix Q = rand_Q();
  const Matrix X = lyap(A, Q);
  EXPECT_LT((A * X + X * A.transpose() + Q).norm(), 1e-12 * Q.norm());
  EXPECT_LT((X - lyap_kron(A, Q)).norm(), 1e-12 * X.norm());
  // A non-symmetric right-hand side and an unstable (but solvable) A.
  const Matrix Qn = rand_B() * rand_B().transpose() + rand_A();
  const Matrix Au = rand_A();
  const Matrix Xn = lyap(Au, Qn);
  EXPECT_LT((Au * Xn + Xn * Au.transpose() + Qn).norm(), 1e-11 * Qn.norm());
  EXPECT_LT((Xn - lyap_kron(Au, Qn)).norm(), 1e-10 * Xn.norm());
}

TEST(Lyap, DiscreteResidualAndKronecker) {
  // Scalar: a² x − x + q = 0 ⇒ x = q / (1 − a²).
  EXPECT_NEAR(dlyap(M1(0.5), M1(3.0))(0, 0), 4.0, 1e-14);
  const Matrix A = 0.4 * rand_A();
  const Matrix Q = rand_Q();
  const Matrix X = dlyap(A, Q);
  EXPECT_LT((A * X * A.transpose() - X + Q).norm(), 1e-12 * Q.norm());
  EXPECT_LT((X - dlyap_kron(A, Q)).norm(), 1e-12 * X.norm());
  // Unstable A without reciprocal pairs is still solvable.
  const Matrix Au = 1.7 * rand_A();
  const Matrix Xu = dlyap(Au, Q);
  EXPECT_LT((Au * Xu * Au.transpose() - Xu + Q).norm(), 1e-10 * (Q.norm() + Xu.norm()));
}

TEST(Lyap, Unsolvable) {
  Matrix Apm(2, 2);
  Apm << 1, 0, 0, -1;  // λ = 1 and −1: A and −A share eigenvalues
  expect_design_error([&] { lyap(Apm, Matrix::Identity(2, 2)); }, "no unique solution");
  Matrix Aosc(2, 2);
  Aosc << 0, 2, -2, 0;  // ±2j
  expect_design_error([&] { lyap(Aosc, Matrix::Identity(2, 2)); }, "no unique solution");
  expect_design_error([&] { lyap(Matrix::Zero(2, 2), Matrix::Identity(2, 2)); },
                      "no unique solution");
  Matrix Arec(2, 2);
  Arec << 2, 1, 0, 0.5;  // 2 · 0.5 = 1
  expect_design_error([&] { dlyap(Arec, Matrix::Identity(2, 2)); }, "reciprocal eigenvalue");
  expect_design_error([&] { dlyap(Matrix::Identity(2, 2), Matrix::Identity(2, 2)); },
                      "reciprocal eigenvalue");
  expect_design_error([&] { lyap(Matrix::Identity(2, 2), Matrix::Identity(3, 3)); },
                      "Q must be 2x2");
  expect_design_error([&] { dlyap(Matrix::Ones(2, 3), Matrix::Identity(2, 2)); },
                      "A must be square");
}

}  // namespace
