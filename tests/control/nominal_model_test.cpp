// Nominal plant models: equilibria and poles against PLANTS.md, Jacobians against central
// finite differences of the right-hand side.
#include "maglev/control/analysis.h"
#include "maglev/control/nominal_model.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

using namespace maglev::control;

namespace {

// Central finite-difference Jacobian of f at (x, u).
void fd_jacobian(const NominalModel& m, const Vector& x, double u, Matrix& A, Matrix& B) {
  const int n = m.states();
  A = Matrix::Zero(n, n);
  B = Matrix::Zero(n, 1);
  Vector fp(n), fm(n);
  for (int j = 0; j < n; ++j) {
    const double h = 1e-6 * std::max(1e-3, std::abs(x(j)));
    Vector xp = x, xm = x;
    xp(j) += h;
    xm(j) -= h;
    m.rhs(xp.data(), u, fp.data());
    m.rhs(xm.data(), u, fm.data());
    A.col(j) = (fp - fm) / (2 * h);
  }
  const double h = 1e-6;
  m.rhs(x.data(), u + h, fp.data());
  m.rhs(x.data(), u - h, fm.data());
  B.col(0) = (fp - fm) / (2 * h);
}

void expect_jacobian_matches(const NominalModel& m, const Vector& x, double u) {
  const Linearization lin = m.linearize(x, u);
  Matrix Afd, Bfd;
  fd_jacobian(m, x, u, Afd, Bfd);
  const double scaleA = std::max(1.0, Afd.cwiseAbs().maxCoeff());
  const double scaleB = std::max(1e-12, Bfd.cwiseAbs().maxCoeff());
  EXPECT_LT((lin.sys.A - Afd).cwiseAbs().maxCoeff() / scaleA, 1e-6) << "A =\n" << lin.sys.A << "\nFD =\n" << Afd;
  EXPECT_LT((lin.sys.B - Bfd).cwiseAbs().maxCoeff() / scaleB, 1e-6) << "B =\n" << lin.sys.B << "\nFD =\n" << Bfd;
  EXPECT_EQ(lin.sys.C(0, m.gap_index()), 1.0);
  EXPECT_EQ(lin.sys.C.sum(), 1.0);
  EXPECT_EQ(lin.sys.D(0, 0), 0.0);
}

std::vector<double> real_parts(const ComplexVector& p) {
  std::vector<double> r;
  for (Eigen::Index k = 0; k < p.size(); ++k) r.push_back(p(k).real());
  std::sort(r.begin(), r.end());
  return r;
}

}  // namespace

TEST(CaucaLowcost, EquilibriumMatchesPaperEq13And18) {
  auto m = make_cauca_lowcost();
  const Equilibrium eq = m->equilibrium(0.005);
  EXPECT_NEAR(eq.x(2), 0.235, 5e-4);                // eq. 13: i = 0.235 A at 5 mm
  EXPECT_NEAR(eq.u, 0.4507 * 0.5 + 0.0692, 5e-4);   // eq. 18 at 0.5 cm
  for (double y_cm = 0.1; y_cm <= 0.8001; y_cm += 0.1) {
    EXPECT_NEAR(m->equilibrium(y_cm / 100).u, 0.4507 * y_cm + 0.0692, 5e-4) << y_cm << " cm";
  }
  // At equilibrium the right-hand side vanishes.
  Vector dx(3);
  m->rhs(eq.x.data(), eq.u, dx.data());
  EXPECT_LT(dx.cwiseAbs().maxCoeff(), 1e-12);
}

TEST(CaucaLowcost, LinearizationHasOneUnstablePoleNear65) {
  auto m = make_cauca_lowcost();
  const auto p = real_parts(poles(m->linearize_at_gap(0.005).sys));
  ASSERT_EQ(p.size(), 3u);
  EXPECT_LT(p[1], 0.0);
  EXPECT_NEAR(p[2], 65.0, 2.0);
}

TEST(CaucaLowcost, JacobianMatchesFiniteDifferences) {
  auto m = make_cauca_lowcost();
  expect_jacobian_matches(*m, m->equilibrium(0.005).x, m->equilibrium(0.005).u);
  Vector x(3);
  x << 0.0032, -0.21, 0.31;   // off equilibrium, moving
  expect_jacobian_matches(*m, x, 0.42);
  x << 0.0071, 0.15, 0.05;
  expect_jacobian_matches(*m, x, 0.8);
}

TEST(Ecp730, EquilibriumAt2cmIs1582mV) {
  auto m = make_ecp_730();
  const Equilibrium eq = m->equilibrium(0.02);
  EXPECT_NEAR(eq.u, 1.582, 1e-3);   // PLANTS.md: u_eq(2 cm) = m g b (y + a)^4 = 1.582 V
  Vector dx(2);
  m->rhs(eq.x.data(), eq.u, dx.data());
  EXPECT_LT(std::abs(dx(1)), 1e-12);
  // Above about 4 cm the 3.5 V limit cannot hold the magnet.
  EXPECT_THROW(m->equilibrium(0.045), ParameterError);
  EXPECT_NO_THROW(m->equilibrium(0.038));
}

TEST(Ecp730, JacobianMatchesFiniteDifferences) {
  auto m = make_ecp_730();
  const Equilibrium eq = m->equilibrium(0.02);
  expect_jacobian_matches(*m, eq.x, eq.u);
  Vector x(2);
  x << 0.005, 0.3;
  expect_jacobian_matches(*m, x, -1.2);
  // Linearization at 2 cm: λ² + c1 λ + 4g/(y + a) = 0 (stable, lightly damped).
  const ComplexVector p = poles(m->linearize_at_gap(0.02).sys);
  const double w2 = 4 * 9.81 / (0.02 + 0.0717184);
  EXPECT_NEAR((p(0) * p(1)).real(), w2, 1e-6 * w2);
  EXPECT_NEAR(-(p(0) + p(1)).real(), 8.563, 1e-9);
}

TEST(QuanserMaglev, EquilibriumAndPolesMatchPlants) {
  auto m = make_quanser_maglev();
  const Equilibrium eq = m->equilibrium(0.009);
  EXPECT_NEAR(eq.x(0), 1.1264, 1e-4);   // I_eq
  EXPECT_NEAR(eq.u, 10.95, 1e-2);       // V_eq = R I_eq
  const auto p = real_parts(poles(m->linearize(eq.x, eq.u).sys));
  ASSERT_EQ(p.size(), 3u);
  const double w = std::sqrt(2 * 9.79 / 0.009);
  EXPECT_NEAR(w, 46.6, 0.05);
  EXPECT_NEAR(p[0], -w, 1e-6 * w);
  EXPECT_NEAR(p[1], -9.72 / 0.41, 1e-9);
  EXPECT_NEAR(p[2], w, 1e-6 * w);
}

TEST(QuanserMaglev, JacobianMatchesFiniteDifferencesAndPaperEq11) {
  auto m = make_quanser_maglev();
  const Equilibrium eq = m->equilibrium(0.009);
  expect_jacobian_matches(*m, eq.x, eq.u);
  const Matrix A = m->linearize(eq.x, eq.u).sys.A;   // order (i, z, v)
  // eq. 11: A31 = −(1/Z) sqrt(2 Km g / m), A32 = 2g/Z.
  EXPECT_NEAR(A(2, 0), -std::sqrt(2 * 8.5e-5 * 9.79 / 0.068) / 0.009, 1e-9);
  EXPECT_NEAR(A(2, 1), 2 * 9.79 / 0.009, 1e-9);
  Vector x(3);
  x << 0.8, 0.012, -0.05;
  expect_jacobian_matches(*m, x, 14.0);
}

TEST(NominalModel, GapFirstOrderPutsTheGapFirst) {
  auto q = make_quanser_maglev();
  EXPECT_EQ(gap_first_order(*q), (std::vector<int>{1, 0, 2}));   // (z, i, v): the paper's ξ
  auto c = make_cauca_lowcost();
  EXPECT_EQ(gap_first_order(*c), (std::vector<int>{0, 1, 2}));
  const StateSpace s = to_gap_first(q->linearize_at_gap(0.009).sys, gap_first_order(*q));
  EXPECT_EQ(s.C(0, 0), 1.0);
  EXPECT_NEAR(s.A(0, 2), 1.0, 0);             // z' = v
  EXPECT_NEAR(s.B(1, 0), 1 / 0.41, 1e-12);    // ī' = ū / Lc
}

TEST(NominalModel, ParametersAreDocumentedAndChecked) {
  for (const auto& name : preset_names()) {
    auto m = make_nominal_model(name);
    ASSERT_FALSE(m->parameter_specs().empty());
    for (const auto& s : m->parameter_specs()) {
      EXPECT_FALSE(s.unit.empty()) << s.name;
      EXPECT_FALSE(s.description.empty()) << s.name;
      const double v = m->get(s.name);
      EXPECT_GE(v, s.min) << s.name;
      EXPECT_LE(v, s.max) << s.name;
    }
  }
  auto m = make_quanser_maglev();
  m->set("Km_N_m2_A2", 9.35e-5);
  EXPECT_DOUBLE_EQ(m->get("Km_N_m2_A2"), 9.35e-5);
  try {
    m->set("mass_kg", -1.0);
    FAIL() << "negative mass accepted";
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("mass_kg = -1"), std::string::npos) << e.what();
  }
  try {
    m->set("massa", 1.0);
    FAIL() << "unknown name accepted";
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("known: resistance_Ohm"), std::string::npos) << e.what();
  }
  EXPECT_THROW(m->set("gap_min_m", 0.05), ParameterError);   // above gap_max_m: refused
  EXPECT_DOUBLE_EQ(m->get("gap_min_m"), 0.001);              // and nothing changed
  EXPECT_THROW(make_nominal_model("levitron"), ParameterError);
  EXPECT_THROW(m->equilibrium(0.5), ParameterError);         // outside the travel
}
