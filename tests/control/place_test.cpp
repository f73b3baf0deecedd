// Tests of place, observer_gain and reduced_order_observer.
#include "maglev/control/place.h"

#include <gtest/gtest.h>

#include <unsupported/Eigen/MatrixFunctions>

#include <algorithm>
#include <cmath>
#include <complex>
#include <string>
#include <vector>

namespace {

using maglev::control::ComplexVector;
using maglev::control::DesignError;
using maglev::control::Matrix;
using maglev::control::observer_gain;
using maglev::control::place;
using maglev::control::reduced_order_observer;
using maglev::control::Vector;
using cd = std::complex<double>;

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

ComplexVector eig(const Matrix& M) {
  Eigen::EigenSolver<Matrix> es(M, false);
  return es.eigenvalues();
}

// eig(M) equals `want` (sorted compare) to `rel` relative.
void expect_eigs(const Matrix& M, const ComplexVector& want, double rel = 1e-6) {
  const auto got = sorted(eig(M));
  const auto exp = sorted(want);
  ASSERT_EQ(got.size(), exp.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_LE(std::abs(got[i] - exp[i]), rel * std::abs(exp[i]))
        << "eigenvalue " << i << ": got " << got[i] << ", want " << exp[i];
  }
}

ComplexVector cv(std::initializer_list<cd> l) {
  ComplexVector v(static_cast<Eigen::Index>(l.size()));
  Eigen::Index i = 0;
  for (cd x : l) v(i++) = x;
  return v;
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

struct QuanserPlant {  // ξ = (z̄, ī, v)
  double R = 9.72, Lc = 0.41, m = 0.068, Km = 8.5e-5, g = 9.79, Z = 0.009;
  double k = std::sqrt(2.0 * Km * g / m) / Z;
  Matrix A, B;
  QuanserPlant() {
    A = Matrix(3, 3);
    A << 0, 0, 1,        //
        0, -R / Lc, 0,   //
        2 * g / Z, -k, 0;
    B = Matrix(3, 1);
    B << 0, 1 / Lc, 0;
  }
};

Matrix siso_A() {
  Matrix A(4, 4);
  A << 0.3, 1.2, -0.4, 0.0,   //
      -0.7, 0.1, 0.9, 0.5,    //
      0.2, -1.1, 0.6, 1.3,    //
      0.8, 0.0, -0.3, -0.2;
  return A;
}
Matrix siso_B() {
  Matrix B(4, 1);
  B << 0.5, -1.0, 0.3, 0.8;
  return B;
}

TEST(Place, EcpDoubleIntegratorExactGain) {
  // (s + 16)(s + 84) = s² + 100 s + 1344 and A − BK = [0 1; −k1 −k2] ⇒ K = [1344, 100].
  Matrix A(2, 2);
  A << 0, 1, 0, 0;
  Matrix B(2, 1);
  B << 0, 1;
  const auto r = place(A, B, cv({-16.0, -84.0}));
  EXPECT_NEAR(r.K(0, 0), 1344.0, 1344.0 * 1e-9);
  EXPECT_NEAR(r.K(0, 1), 100.0, 100.0 * 1e-9);
  expect_eigs(A - B * r.K, cv({-16.0, -84.0}), 1e-12);
}

TEST(Place, SisoRealPoles) {
  const Matrix A = siso_A(), B = siso_B();
  const ComplexVector p = cv({-1.0, -2.0, -3.0, -4.5});
  const auto r = place(A, B, p);
  ASSERT_EQ(r.K.rows(), 1);
  ASSERT_EQ(r.K.cols(), 4);
  expect_eigs(A - B * r.K, p);
  expect_eigs(A - B * r.K, r.closed_loop_poles, 1e-12);
}

TEST(Place, SisoComplexPairs) {
  const Matrix A = siso_A(), B = siso_B();
  const ComplexVector p = cv({{-1.0, 2.0}, {-3.0, 0.5}, {-1.0, -2.0}, {-3.0, -0.5}});
  const auto r = place(A, B, p);
  EXPECT_TRUE(r.K.allFinite());
  expect_eigs(A - B * r.K, p);
}

TEST(Place, SisoRepeatedPolesAndMaglevScale) {
  // The Quanser plant: entries up to 2175 (2g/Z) and widely spread poles.
  const QuanserPlant q;
  const ComplexVector p = cv({{-80.0, 60.0}, {-80.0, -60.0}, -300.0});
  const auto r = place(q.A, q.B, p);
  expect_eigs(q.A - q.B * r.K, p);
  // A repeated real pole (Ackermann is exact for it; eigenvalues of a Jordan block are
  // sensitive, so compare the characteristic polynomial instead: (s + 50)³).
  const auto r2 = place(q.A, q.B, cv({-50.0, -50.0, -50.0}));
  const Matrix Acl = q.A - q.B * r2.K;
  // s³ + c2 s² + c1 s + c0 = (s+50)³ ⇔ trace = −150, sum of principal 2×2 minors = 7500, det = −125000.
  const double tr = Acl.trace();
  double minors = 0.0;
  for (int i = 0; i < 3; ++i) {
    for (int j = i + 1; j < 3; ++j) minors += Acl(i, i) * Acl(j, j) - Acl(i, j) * Acl(j, i);
  }
  EXPECT_NEAR(tr, -150.0, 150.0 * 1e-9);
  EXPECT_NEAR(minors, 7500.0, 7500.0 * 1e-9);
  EXPECT_NEAR(Acl.determinant(), -125000.0, 125000.0 * 1e-9);
}

TEST(Place, TwoInputs) {
  Matrix A(4, 4);
  A << 0.0, 1.0, 0.0, 0.0,   //
      2.0, -0.5, 1.0, 0.0,   //
      0.0, 0.0, 0.0, 1.0,    //
      0.3, 0.0, -1.5, 0.2;
  Matrix B(4, 2);
  B << 0, 0,  //
      1, 0,   //
      0, 0,   //
      0, 2;
  const ComplexVector p = cv({{-2.0, 1.0}, {-2.0, -1.0}, -3.0, -5.0});
  const auto r = place(A, B, p);
  ASSERT_EQ(r.K.rows(), 2);
  ASSERT_EQ(r.K.cols(), 4);
  expect_eigs(A - B * r.K, p);
  // Deterministic: the same call gives the same gain.
  EXPECT_EQ((place(A, B, p).K - r.K).norm(), 0.0);
}

TEST(Place, TwoInputsNeitherColumnAloneControls) {
  // A = diag(1, 2, 3, 4); column 1 reaches states 1–2 only, column 2 states 3–4 only, so the
  // Heymann reduction has to couple them.
  const Matrix A = Vector((Vector(4) << 1, 2, 3, 4).finished()).asDiagonal();
  Matrix B(4, 2);
  B << 1, 0,  //
      1, 0,   //
      0, 1,   //
      0, 1;
  const ComplexVector p = cv({-1.0, -2.0, {-3.0, 1.0}, {-3.0, -1.0}});
  const auto r = place(A, B, p);
  expect_eigs(A - B * r.K, p);
}

// Deterministic pseudo-random entries in [−1, 1] (a fixed LCG, so every platform agrees).
Matrix lcg_matrix(Eigen::Index r, Eigen::Index c, unsigned seed) {
  unsigned long long x = seed;
  Matrix M(r, c);
  for (Eigen::Index i = 0; i < r; ++i) {
    for (Eigen::Index j = 0; j < c; ++j) {
      x = x * 6364136223846793005ULL + 1442695040888963407ULL;
      M(i, j) = static_cast<double>(x >> 11) / static_cast<double>(1ULL << 53) * 2.0 - 1.0;
    }
  }
  return M;
}

TEST(Place, LargerSystems) {
  // 8 states, 3 inputs, and 7 states, 1 input: still accurate to well below 1e-6.
  const ComplexVector p8 = cv({{-1.0, 0.5}, {-1.0, -0.5}, -1.5, -2.0, {-2.5, 1.0}, {-2.5, -1.0},
                               -3.0, -3.5});
  const Matrix A8 = lcg_matrix(8, 8, 1), B8 = lcg_matrix(8, 3, 2);
  expect_eigs(A8 - B8 * place(A8, B8, p8).K, p8);
  const ComplexVector p7 = cv({{-1.0, 0.5}, {-1.0, -0.5}, -1.5, -2.0, {-2.5, 1.0}, {-2.5, -1.0},
                               -3.0});
  const Matrix A7 = lcg_matrix(7, 7, 3), B7 = lcg_matrix(7, 1, 4);
  expect_eigs(A7 - B7 * place(A7, B7, p7).K, p7);
}

TEST(Place, Errors) {
  const Matrix A = Vector((Vector(2) << 1, 2).finished()).asDiagonal();
  Matrix B(2, 1);
  B << 1, 0;
  expect_design_error([&] { place(A, B, cv({-1.0, -2.0})); }, "uncontrollable (A, B)");
  Matrix B2(2, 1);
  B2 << 1, 1;
  expect_design_error([&] { place(A, B2, cv({{-1.0, 1.0}, -2.0})); }, "conjugate pairs");
  expect_design_error([&] { place(A, B2, cv({{-1.0, 1.0}, {-1.0, 1.0}})); }, "conjugate pairs");
  expect_design_error([&] { place(A, B2, cv({-1.0})); }, "poles must have 2 entries");
  expect_design_error([&] { place(A, Matrix::Ones(3, 1), cv({-1.0, -2.0})); }, "B must have 2 rows");
  expect_design_error([&] { place(A, B2, cv({-1.0, std::nan("")})); }, "finite");
  expect_design_error([&] { place(Matrix::Ones(2, 3), B2, cv({-1.0, -2.0})); }, "square");
}

TEST(ObserverGain, DualOfPlace) {
  const Matrix A = siso_A();
  const Matrix C = siso_B().transpose();
  const ComplexVector p = cv({{-4.0, 3.0}, {-4.0, -3.0}, -6.0, -7.0});
  const auto r = observer_gain(A, C, p);
  ASSERT_EQ(r.L.rows(), 4);
  ASSERT_EQ(r.L.cols(), 1);
  expect_eigs(A - r.L * C, p);
  EXPECT_LT((r.L - place(A.transpose(), C.transpose(), p).K.transpose()).norm(),
            1e-12 * r.L.norm());
  expect_eigs(A - r.L * C, r.observer_poles, 1e-12);

  const Matrix Ad = Vector((Vector(2) << 1, 2).finished()).asDiagonal();
  Matrix Cu(1, 2);
  Cu << 1, 0;
  expect_design_error([&] { observer_gain(Ad, Cu, cv({-1.0, -2.0})); }, "unobservable (A, C)");
  expect_design_error([&] { observer_gain(Ad, Matrix::Ones(1, 3), cv({-1.0, -2.0})); },
                      "C must have 2 columns");
}

TEST(ReducedOrderObserver, QuanserGopinath) {
  const QuanserPlant q;
  const ComplexVector p = cv({{-160.0, 100.0}, {-160.0, -100.0}});
  const auto r = reduced_order_observer(q.A, q.B, 1, p);
  ASSERT_EQ(r.L.rows(), 2);
  ASSERT_EQ(r.L.cols(), 1);
  expect_eigs(r.M, p, 1e-9);
  expect_eigs(r.M, r.observer_poles, 1e-12);

  // By hand: A11 = 0, A12 = [0 1], A21 = [0; 2g/Z], A22 = [−R/Lc 0; −k 0], L = [l1; l2]:
  // M = [−R/Lc, −l1; −k, −l2], det(sI − M) = s² + (R/Lc + l2) s + (R/Lc)·l2 − k·l1
  //    = (s + 160)² + 100² = s² + 320 s + 35600.
  const double a = q.R / q.Lc;
  const double l2 = 320.0 - a;
  const double l1 = (a * l2 - 35600.0) / q.k;
  EXPECT_NEAR(r.L(0, 0), l1, 1e-9 * std::abs(l1));
  EXPECT_NEAR(r.L(1, 0), l2, 1e-9 * std::abs(l2));

  // The header's formulas.
  const Matrix A11 = q.A.topLeftCorner(1, 1), A12 = q.A.topRightCorner(1, 2);
  const Matrix A21 = q.A.bottomLeftCorner(2, 1), A22 = q.A.bottomRightCorner(2, 2);
  const Matrix B1 = q.B.topRows(1), B2 = q.B.bottomRows(2);
  EXPECT_LT((r.M - (A22 - r.L * A12)).norm(), 1e-12 * r.M.norm());
  EXPECT_LT((r.N - (B2 - r.L * B1)).norm(), 1e-12 * r.N.norm());
  EXPECT_LT((r.P - (A21 + r.M * r.L - r.L * A11)).norm(), 1e-12 * r.P.norm());

  // Error dynamics, algebraically: for any x, u and observer state ẑ,
  // z = x_u − L x_m obeys z' = [−L I](A x + B u) and ẑ' = M ẑ + N u + P x_m; then
  // (z − ẑ)' must equal M (z − ẑ).
  const Vector xs[] = {(Vector(3) << 0.002, 0.7, -0.05).finished(),
                       (Vector(3) << -0.001, 1.3, 0.2).finished()};
  const double us[] = {3.0, -1.5};
  const Vector zh = (Vector(2) << 0.4, -0.3).finished();
  Matrix T(2, 3);  // z = T x
  T << -r.L, Matrix::Identity(2, 2);
  for (int c = 0; c < 2; ++c) {
    const Vector& x = xs[c];
    const Vector z = T * x;
    const Vector zdot = T * (q.A * x + q.B * us[c]);
    const Vector zhdot = r.M * zh + r.N * us[c] + r.P * x.head(1);
    const Vector e = z - zh;
    EXPECT_LT((zdot - zhdot - r.M * e).norm(), 1e-9 * (zdot.norm() + zhdot.norm()));
  }
}

TEST(ReducedOrderObserver, SimulatedErrorDecaysAsExpM) {
  // Plant and observer integrated together by RK4 with u(t) = sin(20 t); the estimation error
  // x̂_u − x_u must follow e(t) = e^(M t) e(0).
  const QuanserPlant q;
  const auto r = reduced_order_observer(q.A, q.B, 1, cv({{-160.0, 100.0}, {-160.0, -100.0}}));
  Vector s(5);  // (x, ẑ)
  s << 0.001, 0.2, -0.01, 0.0, 0.0;
  auto f = [&](double t, const Vector& st) {
    const double u = std::sin(20.0 * t);
    Vector d(5);
    d.head(3) = q.A * st.head(3) + q.B * u;
    d.tail(2) = r.M * st.tail(2) + r.N * u + r.P * st.head(1);
    return d;
  };
  auto err = [&](const Vector& st) {
    const Vector xu_hat = st.tail(2) + r.L * st.head(1);
    return Vector(xu_hat - st.segment(1, 2));
  };
  const Vector e0 = err(s);
  const double h = 1e-5;
  double t = 0.0;
  for (int i = 0; i < 3000; ++i) {
    const Vector k1 = f(t, s);
    const Vector k2 = f(t + h / 2, s + h / 2 * k1);
    const Vector k3 = f(t + h / 2, s + h / 2 * k2);
    const Vector k4 = f(t + h, s + h * k3);
    s += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
    t += h;
  }
  const Matrix Mt = r.M * t;
  const Vector expected = Mt.exp() * e0;
  // The error decays roughly like e^(−160 t) (≈ 8e-3 at t = 0.03 s); compare with a tolerance
  // tied to the initial error (RK4 with h·|λ| ≈ 2e-3 is accurate far beyond it).
  EXPECT_LT((err(s) - expected).norm(), 1e-8 * e0.norm());
  EXPECT_LT(err(s).norm(), 0.02 * e0.norm());
}

TEST(ReducedOrderObserver, Errors) {
  const QuanserPlant q;
  const ComplexVector p2 = cv({-10.0, -20.0});
  expect_design_error([&] { reduced_order_observer(q.A, q.B, 0, p2); }, "measured must be in");
  expect_design_error([&] { reduced_order_observer(q.A, q.B, 3, p2); }, "measured must be in");
  expect_design_error([&] { reduced_order_observer(q.A, q.B, 1, cv({-10.0})); },
                      "poles must have 2 entries");
  expect_design_error([&] { reduced_order_observer(q.A, Matrix::Ones(2, 1), 1, p2); },
                      "B must have 3 rows");
  // Measuring the current only: the current (ī' = −R/Lc ī + u/Lc) does not see z̄ or v.
  Matrix Ai(3, 3);  // order (ī, z̄, v)
  Ai << -q.R / q.Lc, 0, 0,  //
      0, 0, 1,              //
      -q.k, 2 * q.g / q.Z, 0;
  Matrix Bi(3, 1);
  Bi << 1 / q.Lc, 0, 0;
  expect_design_error([&] { reduced_order_observer(Ai, Bi, 1, p2); }, "unobservable (A22, A12)");
}

}  // namespace
