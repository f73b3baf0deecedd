// The controllers of the core: each law against hand-computed values, invalid measurements,
// and no allocation inside step().
#include "alloc_counter.h"

#include "maglev/control/feedback_linearization.h"
#include "maglev/control/linear_controller.h"
#include "maglev/control/lqr.h"
#include "maglev/control/lqr_integral_observer.h"
#include "maglev/control/open_loop.h"
#include "maglev/control/pid_controller.h"
#include "maglev/control/state_feedback.h"

#include <gtest/gtest.h>

#include <cmath>

using namespace maglev::control;

namespace {

PidParams table4() {
  PidParams p;
  p.offset = 0.295;
  p.Kp = -0.643;
  p.Td_s = 0.079;
  p.error_scale = 100;   // gains per cm
  p.sample_time_s = 1e-3;
  return p;
}

Measurement gap(double y, double i = kNaN) {
  Measurement m;
  m.gap_m = y;
  m.current_A = i;
  return m;
}

// Runs step() n times and returns how many heap allocations happened.
long allocations_during(Controller& c, int n) {
  const long before = maglev::test::allocations();
  double y = 0.005;
  for (int k = 0; k < n; ++k) {
    const Command cmd = c.step(gap(y + 1e-4 * std::sin(k * 0.01), 1.1), 0.005 + 1e-4 * (k % 100 > 50));
    y += 1e-7 * cmd.value;
  }
  return maglev::test::allocations() - before;
}

}  // namespace

TEST(PidController, Table4ProportionalAndRawDerivativeInPaperUnits) {
  PidController c(table4(), "pd");
  // r − y = 1 mm = 0.1 cm, first sample: D = 0 → u = 0.295 − 0.643·0.1.
  Command u = c.step(gap(0.004), 0.005);
  EXPECT_NEAR(u.value, 0.295 - 0.643 * 0.1, 1e-12);
  EXPECT_EQ(u.status, StepStatus::ok);
  // Next sample the error is 0.1001 cm: D = (0.1001 − 0.1)/1e-3 = 0.1 cm/s.
  u = c.step(gap(0.003999), 0.005);
  EXPECT_NEAR(u.value, 0.295 - 0.643 * (0.1001 + 0.079 * 0.1), 1e-9);
  // Estimates are reported in SI: de/dt = 1 µm / 1 ms = 1 mm/s.
  EXPECT_NEAR(c.estimates()[0], 1e-3, 1e-9);
}

TEST(PidController, SaturatesToTheOutputRange) {
  PidController c(table4(), "pd");
  const Command u = c.step(gap(0.020), 0.001);   // e = −1.9 cm → u = 0.295 + 1.22 → 1
  EXPECT_TRUE(u.saturated());
  EXPECT_EQ(u.value, 1.0);
  EXPECT_NEAR(u.unsaturated, 0.295 + 0.643 * 1.9, 1e-12);
  const Command v = c.step(gap(0.001), 0.008);
  EXPECT_TRUE(v.saturated());
  EXPECT_EQ(v.value, 0.0);
  EXPECT_LT(v.unsaturated, 0.0);
}

TEST(PidController, DerivativeFilterIsFirstOrderBackwardEuler) {
  PidParams p = table4();
  p.Kp = 1.0;
  p.offset = 0.0;
  p.Td_s = 1.0;
  p.error_scale = 1.0;
  p.output_min = -1e9;
  p.output_max = 1e9;
  p.derivative_filter_s = 9e-3;   // Tf = 9 Ts
  PidController c(p, "pd");
  c.step(gap(0.0), 0.0);
  // A unit ramp of the error (slope 1 per sample = 1000 /s): D approaches 1000 geometrically
  // with ratio Tf/(Tf + Ts) = 0.9.
  double e = 0.0;
  for (int k = 1; k <= 30; ++k) {
    e += 1.0;
    c.step(gap(-e), 0.0);
    const double expected = 1000.0 * (1.0 - std::pow(0.9, k));
    EXPECT_NEAR(c.estimates()[0], expected, 1e-6 * 1000) << k;
  }
}

TEST(PidController, DerivativeOnMeasurementIgnoresSetpointSteps) {
  PidParams p = table4();
  p.derivative_on = DerivativeOn::measurement;
  PidController c(p, "pd");
  c.step(gap(0.005), 0.005);
  const Command u = c.step(gap(0.005), 0.006);   // setpoint jumps, gap still
  EXPECT_NEAR(u.value, 0.295 - 0.643 * 0.1, 1e-12);   // proportional only: no derivative kick
}

TEST(PidController, IntegralAndClampingAntiWindup) {
  PidParams p;
  p.Kp = 2.0;
  p.Ti_s = 0.5;
  p.offset = 0.0;
  p.output_min = -10;
  p.output_max = 10;
  p.sample_time_s = 0.01;
  PidController c(p, "pid");
  // Constant error 1: u[k] = 2 (1 + k·0.01/0.5).
  for (int k = 0; k < 10; ++k) {
    const Command u = c.step(gap(0.0), 1.0);
    EXPECT_NEAR(u.value, 2.0 * (1.0 + k * 0.02), 1e-12) << k;
  }
  // Saturate: error 100 → output clamped at 10 and the integral stops growing.
  c.step(gap(0.0), 100.0);
  const double frozen = c.estimates()[1];
  for (int k = 0; k < 50; ++k) c.step(gap(0.0), 100.0);
  EXPECT_DOUBLE_EQ(c.estimates()[1], frozen);
  // Without anti-windup it would keep integrating.
  p.anti_windup = AntiWindup::none;
  PidController w(p, "pid");
  for (int k = 0; k < 50; ++k) w.step(gap(0.0), 100.0);
  EXPECT_GT(w.estimates()[1], frozen * 5);
}

TEST(PidController, RefusesBadParameters) {
  PidParams p = table4();
  p.sample_time_s = 0.0;
  EXPECT_THROW(PidController(p, "pd"), ParameterError);
  p = table4();
  p.Td_s = -1;
  try {
    PidController c(p, "pd");
    FAIL();
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("Td_s"), std::string::npos);
  }
  p = table4();
  p.Ti_s = 1.0;
  EXPECT_THROW(PidController(p, "pd"), ParameterError);   // a pd has no integral
  p = table4();
  p.output_min = 1;
  p.output_max = 0;
  EXPECT_THROW(PidController(p, "pd"), ParameterError);
}

TEST(Controllers, InvalidMeasurementHoldsTheLastCommand) {
  PidController c(table4(), "pd");
  const Command a = c.step(gap(0.0045), 0.005);
  const Command b = c.step(gap(kNaN), 0.005);
  EXPECT_EQ(b.status, StepStatus::invalid_measurement);
  EXPECT_EQ(b.value, a.value);
  // The state did not advance: the next valid sample behaves as if the NaN never came.
  PidController ref(table4(), "pd");
  ref.step(gap(0.0045), 0.005);
  EXPECT_DOUBLE_EQ(c.step(gap(0.0044), 0.005).value, ref.step(gap(0.0044), 0.005).value);

  auto q = make_quanser_maglev();
  StateFeedbackParams sp;
  sp.Q = Vector::Ones(3);
  StateFeedbackController sf(*q, sp);
  EXPECT_EQ(sf.step(gap(0.009), 0.009).status, StepStatus::invalid_measurement);   // no current
}

TEST(FeedbackLinearization, CancelsGravityAtEquilibrium) {
  FeedbackLinearizationParams p;
  FeedbackLinearizationController c(p, FlMode::fl);
  // Observer starts at (y, 0): at y = r the law holds the equilibrium u = m g b (y + a)^4.
  const Command u = c.step(gap(0.02), 0.02);
  EXPECT_NEAR(u.value, 1.582, 1e-3);
  EXPECT_DOUBLE_EQ(c.estimates()[0], 0.02);
  EXPECT_DOUBLE_EQ(c.estimates()[1], 0.0);
  // Below the setpoint by 1 mm: v = k1·1 mm on top of g.
  FeedbackLinearizationController d(p, FlMode::fl);
  const double y = 0.019, s = y + p.a_m;
  const double expected = p.mass_kg * p.b_V_N_m4 * std::pow(s, 4) * (p.gravity_m_s2 + p.k1 * 0.001);
  EXPECT_NEAR(d.step(gap(y), 0.02).value, expected, 1e-9);
}

TEST(FeedbackLinearization, ObserverConvergesToTheTrueState) {
  // A trajectory of the nominal model under a constant input; the observer, started wrong,
  // converges to it (error dynamics poles from h1, h2: s² + (h1 + c1)s + ... ≈ −99 ± j).
  auto m = make_ecp_730();
  FeedbackLinearizationParams p;
  p.output_min = -3.5;
  p.output_max = 3.5;
  FeedbackLinearizationController c(p, FlMode::fl);
  Vector x(2);
  x << 0.015, 0.0;
  Vector dx(2);
  double u = c.step(gap(0.012), 0.015).value;   // observer starts at 12 mm
  for (int k = 0; k < 200; ++k) {
    for (int s = 0; s < 100; ++s) {   // fine Euler integration of the true plant
      m->rhs(x.data(), u, dx.data());
      x += 1e-5 * dx;
    }
    u = c.step(gap(x(0)), 0.015).value;
  }
  EXPECT_NEAR(c.estimates()[0], x(0), 2e-5);
  EXPECT_NEAR(c.estimates()[1], x(1), 2e-3);
}

TEST(FeedbackLinearization, SwitchedRegionNeedsSmallErrorAndSmallRate) {
  FeedbackLinearizationParams p;
  // Far from the setpoint: outside S, the integral grows with the error.
  FeedbackLinearizationController c(p, FlMode::fl_switched);
  c.step(gap(0.015), 0.02);
  EXPECT_EQ(c.estimates()[4], 0.0);
  EXPECT_EQ(c.estimates()[2], 0.0);                    // the integral this sample started from
  c.step(gap(0.015), 0.02);
  EXPECT_NEAR(c.estimates()[2], 1e-3 * 0.005, 1e-15);  // one forward-Euler step of e = 5 mm
  // Within 0.4 mm and still (observer starts at rest): inside S, no integration this sample,
  // and the outer output is the frozen integral path plus the lead-lag (bumpless start).
  FeedbackLinearizationController d(p, FlMode::fl_switched);
  d.step(gap(0.0199), 0.02);
  EXPECT_EQ(d.estimates()[4], 1.0);
  EXPECT_EQ(d.estimates()[2], 0.0);
  EXPECT_NEAR(d.estimates()[3], 18.8286 * 50.55 / 100 * 1e-4, 1e-12);
  // A 0.5 mm error is outside S whatever the rate.
  FeedbackLinearizationController e(p, FlMode::fl_switched);
  e.step(gap(0.0195), 0.02);
  EXPECT_EQ(e.estimates()[4], 0.0);
}

TEST(LqrIntegralObserver, CoriGainsComeFromTheAugmentedLqr) {
  auto q = make_quanser_maglev();
  LqrIntegralObserverParams p;
  p.Q = Vector(4);
  p.Q << 100, 1, 1, 1000;
  p.R = 1;
  p.observer_poles = ComplexVector(2);
  p.observer_poles << std::complex<double>(-160, 100), std::complex<double>(-160, -100);
  LqrIntegralObserverController c(*q, p);
  const auto& d = c.design();
  ASSERT_EQ(d.K.cols(), 4);
  // Independent check: the same augmented problem solved here gives the same K.
  const StateSpace s = to_gap_first(q->linearize_at_gap(0.009).sys, gap_first_order(*q));
  Matrix Aa = Matrix::Zero(4, 4), Ba = Matrix::Zero(4, 1);
  Aa.topLeftCorner(3, 3) = s.A;
  Aa(3, 0) = -1;
  Ba.topRows(3) = s.B;
  const LqrResult r = lqr(Aa, Ba, p.Q.asDiagonal(), Matrix::Identity(1, 1));
  EXPECT_LT((r.K - d.K).norm(), 1e-9 * r.K.norm());
  // Every closed-loop pole is stable; the integral one is very slow (PLANTS.md: about −0.03).
  double slowest = -1e9;
  for (Eigen::Index k = 0; k < 4; ++k) {
    EXPECT_LT(d.closed_loop_poles(k).real(), 0.0);
    slowest = std::max(slowest, d.closed_loop_poles(k).real());
  }
  EXPECT_NEAR(slowest, -0.03, 0.01);
  for (Eigen::Index k = 0; k < 2; ++k) EXPECT_NEAR(d.observer_poles(k).real(), -160, 1e-6);
  // At equilibrium with zero integral the command is V_eq.
  EXPECT_NEAR(c.step(gap(0.009), 0.009).value, d.u_eq, 1e-9);
  EXPECT_NEAR(d.u_eq, 10.95, 0.01);
}

TEST(StateFeedback, EquilibriumFormTracksTheReferenceEquilibrium) {
  auto q = make_quanser_maglev();
  StateFeedbackParams p;
  p.Q = Vector(3);
  p.Q << 1000, 1, 1;
  StateFeedbackController c(*q, p);
  // At the reference's own equilibrium (10 mm, its current) the command is R·i_r.
  const double i_r = 0.010 * std::sqrt(2 * 0.068 * 9.79 / 8.5e-5);
  EXPECT_NEAR(c.step(gap(0.010, i_r), 0.010).value, 9.72 * i_r, 1e-9);
  // Form (a) at the same point pushes back toward the old equilibrium current.
  p.reference_form = ReferenceForm::error;
  StateFeedbackController a(*q, p);
  const Command ua = a.step(gap(0.010, i_r), 0.010);
  const double K_i = a.design().K(0, 1);
  EXPECT_NEAR(ua.value, a.design().u_eq - K_i * (i_r - a.design().x_eq(0)), 1e-9);
}

TEST(StateFeedback, VelocityFilterIsTustinOfSOverTauSPlusOne) {
  auto q = make_quanser_maglev();
  StateFeedbackParams p;
  p.Q = Vector::Ones(3);
  p.velocity_filter_tau_s = 0.004;
  StateFeedbackController c(*q, p);
  // A ramp of 1 mm/s (1 µm per 1 ms sample): the filtered velocity converges to 1 mm/s.
  for (int k = 0; k < 200; ++k) c.step(gap(0.009 + 1e-6 * k, 1.1), 0.009);
  EXPECT_NEAR(c.estimates()[0], 1e-3, 1e-9);
}

TEST(LinearController, TransferFunctionLeadLagMatchesHandTustin) {
  TransferFunction tf;
  tf.num = Vector(2);
  tf.num << 18.8286, 18.8286 * 50.55;
  tf.den = Vector(2);
  tf.den << 1, 100;
  LinearControllerParams p;
  p.output_min = -1e6;
  p.output_max = 1e6;
  LinearController c(tf, p);
  // Hand Tustin: u[k] = −a u[k−1] + b0 e[k] + b1 e[k−1].
  const double T = 1e-3, cc = 2 / T;
  const double b0 = 18.8286 * (cc + 50.55) / (cc + 100), b1 = 18.8286 * (50.55 - cc) / (cc + 100);
  const double a = (100 - cc) / (cc + 100);
  double u_prev = 0, e_prev = 0;
  for (int k = 0; k < 50; ++k) {
    const double e = std::sin(0.1 * k);
    const double u_hand = -a * u_prev + b0 * e + b1 * e_prev;
    EXPECT_NEAR(c.step(gap(-e), 0.0).value, u_hand, 1e-9) << k;
    u_prev = u_hand;
    e_prev = e;
  }
}

TEST(LinearController, DiscreteStateSpaceWithReferenceAndMeasurementInputs) {
  StateSpace s;   // an integrator of (r − y) plus feedthrough of r
  s.A = Matrix::Identity(1, 1);
  s.B = Matrix{{1e-3, -1e-3}};
  s.C = Matrix::Ones(1, 1);
  s.D = Matrix{{2.0, 0.0}};
  s.dt = 1e-3;
  LinearControllerParams p;
  p.input = LinearInput::reference_and_measurement;
  p.output_min = -100;
  p.output_max = 100;
  LinearController c(s, p);
  EXPECT_NEAR(c.step(gap(0.5), 1.0).value, 2.0, 1e-12);
  EXPECT_NEAR(c.step(gap(0.5), 1.0).value, 2.0 + 0.5e-3, 1e-12);
  s.dt = 2e-3;   // not the loop's sample time
  EXPECT_THROW(LinearController(s, p), ParameterError);
}

TEST(OpenLoop, FollowsItsProfileAndClamps) {
  StepsParams sp;
  sp.initial = 0.2;
  sp.steps = {{0.002, 0.5}, {0.004, 1.7}};
  OpenLoopController c(make_steps(sp), 1e-3, 0.0, 1.0);
  const double expected[] = {0.2, 0.2, 0.5, 0.5, 1.0, 1.0};
  for (double e : expected) EXPECT_DOUBLE_EQ(c.step(gap(0.1), 0.0).value, e);
  c.reset();
  EXPECT_DOUBLE_EQ(c.step(gap(0.1), 0.0).value, 0.2);
}

TEST(Controllers, StepAllocatesNothing) {
  auto q = make_quanser_maglev();
  std::vector<std::unique_ptr<Controller>> all;
  all.push_back(std::make_unique<PidController>(table4(), "pd"));
  PidParams pid = table4();
  pid.Ti_s = 0.5;
  pid.derivative_filter_s = 1e-3;
  all.push_back(std::make_unique<PidController>(pid, "pid"));
  for (FlMode m : {FlMode::fl, FlMode::fl_pi, FlMode::fl_switched})
    all.push_back(std::make_unique<FeedbackLinearizationController>(FeedbackLinearizationParams{}, m));
  LqrIntegralObserverParams cp;
  cp.Q = Vector(4);
  cp.Q << 100, 1, 1, 1000;
  cp.observer_poles = ComplexVector(2);
  cp.observer_poles << std::complex<double>(-160, 100), std::complex<double>(-160, -100);
  all.push_back(std::make_unique<LqrIntegralObserverController>(*q, cp));
  StateFeedbackParams sp;
  sp.Q = Vector(3);
  sp.Q << 1000, 1, 1;
  all.push_back(std::make_unique<StateFeedbackController>(*q, sp));
  TransferFunction tf;
  tf.num = Vector::Ones(3);
  tf.den = Vector(3);
  tf.den << 1, 3, 2;
  LinearControllerParams lp;
  all.push_back(std::make_unique<LinearController>(tf, lp));
  SineParams sine;
  sine.offset = 0.3;
  sine.amplitude = 0.1;
  all.push_back(std::make_unique<OpenLoopController>(make_sine(sine), 1e-3, 0.0, 1.0));
  for (auto& c : all) {
    c->step(gap(0.005, 1.0), 0.005);   // first step may initialize lazily
    EXPECT_EQ(allocations_during(*c, 2000), 0) << c->type();
  }
}
