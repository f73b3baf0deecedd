// The Loop driving the fixed-step nominal plant: the trace it records, and the behaviour
// PLANTS.md describes for the papers' controllers where the nominal model already shows it.
#include "alloc_counter.h"

#include "maglev/control/feedback_linearization.h"
#include "maglev/control/loop.h"
#include "maglev/control/lqr_integral_observer.h"
#include "maglev/control/pid_controller.h"
#include "maglev/control/state_feedback.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <sstream>

using namespace maglev::control;

namespace {

PidParams pd_table(int table, double Ts = 1e-3) {
  PidParams p;
  p.error_scale = 100;
  p.sample_time_s = Ts;
  if (table == 3) {
    p.offset = 0.291, p.Kp = -0.58, p.Td_s = 0.05;
  } else {
    p.offset = 0.295, p.Kp = -0.643, p.Td_s = 0.079;
  }
  return p;
}

// The cauca ball at rest on the 8 mm floor, r = 5 mm.
struct CaucaRun {
  std::unique_ptr<NominalPlant> plant;
  std::unique_ptr<PidController> pd;
  std::unique_ptr<Reference> ref;
  std::unique_ptr<Loop> loop;
  CaucaRun(const PidParams& p, double duration) {
    Vector x0(3);
    x0 << 0.008, 0.0, 0.0;
    plant = std::make_unique<NominalPlant>(make_cauca_lowcost(), x0, p.sample_time_s);
    pd = std::make_unique<PidController>(p, "pd");
    ref = make_constant({0.005});
    loop = std::make_unique<Loop>(*plant, *pd, *ref, duration);
    loop->run();
  }
  std::span<const double> gap() const { return loop->trace().column("gap_m"); }
  // max |y − 5 mm| over t ≥ t0
  double worst_after(double t0) const {
    const auto t = loop->trace().column("t_s");
    double w = 0;
    for (size_t k = 0; k < t.size(); ++k)
      if (t[k] >= t0) w = std::max(w, std::abs(gap()[k] - 0.005));
    return w;
  }
};

}  // namespace

TEST(Loop, RecordsOneRowPerSampleWithNamedColumns) {
  CaucaRun run(pd_table(4), 0.5);
  const Trace& tr = run.loop->trace();
  EXPECT_EQ(tr.rows(), 500u);
  EXPECT_EQ(run.loop->samples_done(), 500);
  const std::vector<std::string> want{"t_s", "reference_m", "gap_m", "measured_gap_m", "command",
                                      "saturated", "velocity_m_per_s", "coil_current_A",
                                      "error_derivative_m_per_s", "error_integral_m_s"};
  EXPECT_EQ(std::vector<std::string>(tr.column_names().begin(), tr.column_names().end()), want);
  EXPECT_DOUBLE_EQ(tr.column("t_s")[499], 0.499);
  EXPECT_DOUBLE_EQ(tr.column("gap_m")[0], 0.008);
  EXPECT_THROW(tr.column("nope"), std::out_of_range);
  std::ostringstream csv;
  tr.write_csv(csv);
  const std::string s = csv.str();
  EXPECT_EQ(std::count(s.begin(), s.end(), '\n'), 501);
  EXPECT_EQ(s.substr(0, s.find('\n')), "t_s,reference_m,gap_m,measured_gap_m,command,saturated,velocity_m_per_s,coil_current_A,error_derivative_m_per_s,error_integral_m_s");
}

TEST(Loop, StepAllocatesNothingOnceStarted) {
  Vector x0(3);
  x0 << 0.008, 0.0, 0.0;
  NominalPlant plant(make_cauca_lowcost(), x0, 1e-3);
  PidController pd(pd_table(4), "pd");
  auto ref = make_constant({0.005});
  Loop loop(plant, pd, *ref, 2.0);
  loop.start();
  const long before = maglev::test::allocations();
  while (loop.step()) {
  }
  EXPECT_EQ(maglev::test::allocations() - before, 0);
  EXPECT_FALSE(loop.step());
}

// The trace keeps its columns in one pooled block (loop.h): growth past the reservation, copies,
// moves and a block reused from a destroyed trace must all read back exactly what was appended.
TEST(Trace, GrowsCopiesMovesAndReusesBlocksWithoutMixingRuns) {
  auto row_of = [](size_t r, double tag) {
    return std::vector<double>{double(r), tag, 1e-3 * double(r), -1.0 * double(r), tag * 2, double(r % 2), tag + double(r)};
  };
  auto check = [&](const Trace& t, size_t rows, double tag) {
    ASSERT_EQ(t.rows(), rows);
    for (size_t c = 0; c < t.columns(); ++c) ASSERT_EQ(t.column(c).size(), rows) << c;
    for (size_t r = 0; r < rows; ++r) {
      const auto want = row_of(r, tag);
      for (size_t c = 0; c < t.columns(); ++c) ASSERT_EQ(t.column(c)[r], want[c]) << "row " << r << " column " << c;
    }
    ASSERT_EQ(t.metric_columns().saturated.size(), rows);
  };
  {
    Trace first({"velocity_m_per_s"}, {});
    first.reserve(5000);
    for (size_t r = 0; r < 5000; ++r) first.append(row_of(r, 7.0));
    check(first, 5000, 7.0);
  }  // its block goes back to the pool
  Trace t({"velocity_m_per_s"}, {});
  t.reserve(4000);  // fits in the block just released: must not show its rows
  EXPECT_EQ(t.rows(), 0u);
  EXPECT_TRUE(t.column(0).empty());
  for (size_t r = 0; r < 2500; ++r) t.append(row_of(r, 3.0));
  check(t, 2500, 3.0);
  for (size_t r = 2500; r < 9000; ++r) t.append(row_of(r, 3.0));  // past the reservation: grows
  check(t, 9000, 3.0);

  Trace unreserved({"velocity_m_per_s"}, {});
  for (size_t r = 0; r < 3000; ++r) unreserved.append(row_of(r, 5.0));
  check(unreserved, 3000, 5.0);

  const Trace copy = t;
  check(copy, 9000, 3.0);
  Trace assigned;
  assigned = unreserved;
  check(assigned, 3000, 5.0);
  check(unreserved, 3000, 5.0);
  Trace moved = std::move(t);
  check(moved, 9000, 3.0);
  EXPECT_EQ(t.rows(), 0u);  // NOLINT(bugprone-use-after-move): a moved-from trace is empty
  moved = std::move(assigned);
  check(moved, 3000, 5.0);
  EXPECT_THROW(moved.append(std::vector<double>(3, 0.0)), std::invalid_argument);
}

TEST(Loop, RefusesMismatchedSampleTimes) {
  Vector x0(3);
  x0 << 0.008, 0.0, 0.0;
  NominalPlant plant(make_cauca_lowcost(), x0, 2e-3);
  PidController pd(pd_table(4), "pd");
  auto ref = make_constant({0.005});
  EXPECT_THROW(Loop(plant, pd, *ref, 1.0), ParameterError);
  NominalPlant plant1(make_cauca_lowcost(), x0, 1e-3);
  EXPECT_THROW(Loop(plant1, pd, *ref, 0.0), ParameterError);
}

// A live change of the controller: the new law acts from the next sample; a law with other
// estimates or another sample time is refused and the loop keeps its controller.
TEST(Loop, SwapsTheControllerAtTheNextSample) {
  Vector x0(3);
  x0 << 0.008, 0.0, 0.0;
  NominalPlant plant(make_cauca_lowcost(), x0, 1e-3);
  PidController table4(pd_table(4), "pd"), table3(pd_table(3), "pd");
  auto ref = make_constant({0.005});
  Loop loop(plant, table4, *ref, 1.0);
  loop.start();
  for (int k = 0; k < 500; ++k) loop.step();
  loop.set_controller(table3);
  EXPECT_EQ(&loop.controller(), &table3);
  while (loop.step()) {
  }
  // the same run with Table 3 from the start differs only from sample 500 on
  NominalPlant plant2(make_cauca_lowcost(), x0, 1e-3);
  PidController again4(pd_table(4), "pd");
  Loop reference_loop(plant2, again4, *ref, 1.0);
  reference_loop.run();
  const auto a = loop.trace().column("command"), b = reference_loop.trace().column("command");
  for (size_t k = 0; k < 500; ++k) ASSERT_EQ(a[k], b[k]) << k;
  EXPECT_NE(a[500], b[500]);

  PidParams other = pd_table(4);
  other.sample_time_s = 2e-3;
  PidController slower(other, "pd");
  EXPECT_THROW(loop.set_controller(slower), ParameterError);
  EXPECT_EQ(&loop.controller(), &table3);
}

// PLANTS.md, cauca-lowcost: Table 4, Ts = 1 ms, from rest on the floor to r = 5 mm: rises and
// settles within about 1 s at 5.0 ± 0.1 mm.
TEST(CaucaLowcostPaper, Table4LevitatesAndSettles) {
  CaucaRun run(pd_table(4), 3.0);
  EXPECT_LT(run.worst_after(1.0), 1e-4) << "not within 5.0 ± 0.1 mm after 1 s";
  const Metrics m = run.loop->metrics();
  EXPECT_LT(std::abs(m.steady_state_error_m), 1e-4);
  EXPECT_LT(m.settling_time_s, 1.2);
}

// Table 3 does not levitate: the ball swings between the stops, hitting them again and again.
TEST(CaucaLowcostPaper, Table3HitsTheStopsAgainAndAgain) {
  CaucaRun run(pd_table(3), 3.0);
  const Metrics m = run.loop->metrics();
  EXPECT_GT(m.contact_events, 5);
  const auto y = run.gap();
  EXPECT_NEAR(*std::min_element(y.begin(), y.end()), 0.001, 1e-9);
  EXPECT_GT(run.worst_after(1.0), 2e-3);
}

// The Table 4 PD has very little phase margin: Ts = 3 ms, or a 1 ms derivative filter, loses it.
TEST(CaucaLowcostPaper, Table4LosesTheBallAt3msOrWithA1msFilter) {
  CaucaRun slow(pd_table(4, 3e-3), 3.0);
  EXPECT_GT(slow.worst_after(1.0), 1e-3);
  PidParams f = pd_table(4);
  f.derivative_filter_s = 1e-3;
  CaucaRun filtered(f, 3.0);
  EXPECT_GT(filtered.worst_after(1.0), 1e-3);
}

// ecp-730 on the nominal model (no dry friction): FL places the poles at −16 and −84, so the
// step from 0.5 cm to 2 cm settles like s² + 100 s + 1344; FL + PI and the switched controller
// reach the setpoint too.
TEST(Ecp730Nominal, FeedbackLinearizationFamilyReachesTheSetpoint) {
  for (FlMode mode : {FlMode::fl, FlMode::fl_pi, FlMode::fl_switched}) {
    Vector x0(2);
    x0 << 0.005, 0.0;
    NominalPlant plant(make_ecp_730(), x0, 1e-3);
    FeedbackLinearizationController c(FeedbackLinearizationParams{}, mode);
    auto ref = make_constant({0.02});
    Loop loop(plant, c, *ref, 5.0);
    loop.run();
    const Metrics m = loop.metrics();
    EXPECT_EQ(m.contact_events, 0) << c.type();
    if (mode != FlMode::fl_switched) {
      EXPECT_LT(std::abs(m.steady_state_error_m), 2e-5) << c.type();
    } else {
      // The switched law freezes the integral where it enters S and holds the error there with
      // the lead-lag alone (DC gain 9.5): the error ends small, inside S, and the integral does
      // not move while inside.
      EXPECT_LT(std::abs(m.steady_state_error_m), 4e-4);
      const auto in = loop.trace().column("in_switching_region");
      const auto xa = loop.trace().column("error_integral_m_s");
      EXPECT_EQ(in.back(), 1.0);
      long inside_pairs = 0;
      for (size_t k = 1; k < in.size(); ++k)
        if (in[k] == 1.0 && in[k - 1] == 1.0) {
          ++inside_pairs;
          EXPECT_EQ(xa[k], xa[k - 1]) << k;
        }
      EXPECT_GT(inside_pairs, 4000);
    }
    if (mode == FlMode::fl) {
      // 2 % settling of 1344/((s+16)(s+84)): about 0.27 s (dominant pole −16; observer start adds a little).
      EXPECT_NEAR(m.settling_time_s, 0.3, 0.1);
      EXPECT_LT(m.overshoot_pct, 1.0);
    }
  }
}

// quanser-maglev on the nominal model, from levitation at 9 mm, a +1 mm step at 1 s:
// CREM form (b) is almost exact; form (a) fights the new equilibrium current and loses the ball;
// CORi tracks slowly (integral pole ≈ −0.03 rad/s) and its observer's current estimate is good.
TEST(QuanserNominal, CremFormsAndCori) {
  auto run = [](Controller& c, double duration) {
    Vector x0(3);
    x0 << 1.1264, 0.009, 0.0;
    auto plant = std::make_unique<NominalPlant>(make_quanser_maglev(), x0, 1e-3);
    StepsParams sp;
    sp.initial = 0.009;
    sp.steps = {{1.0, 0.010}};
    auto ref = make_steps(sp);
    Loop loop(*plant, c, *ref, duration);
    loop.run();
    return loop.metrics();
  };
  auto model = make_quanser_maglev();
  StateFeedbackParams sp;
  sp.Q = Vector(3);
  sp.Q << 1000, 1, 1;
  StateFeedbackController b(*model, sp);
  const Metrics mb = run(b, 5.0);
  EXPECT_EQ(mb.contact_events, 0);
  EXPECT_LT(std::abs(mb.steady_state_error_m), 2e-5);
  EXPECT_LT(mb.mae_m, 5e-5);

  sp.reference_form = ReferenceForm::error;
  StateFeedbackController a(*model, sp);
  const Metrics ma = run(a, 5.0);
  EXPECT_GT(ma.contact_events, 0) << "form (a) should lose the ball on a 1 mm step";

  LqrIntegralObserverParams cp;
  cp.Q = Vector(4);
  cp.Q << 100, 1, 1, 1000;
  cp.observer_poles = ComplexVector(2);
  cp.observer_poles << std::complex<double>(-160, 100), std::complex<double>(-160, -100);
  LqrIntegralObserverController cori(*model, cp);
  const Metrics mc = run(cori, 5.0);
  EXPECT_EQ(mc.contact_events, 0);
  ASSERT_TRUE(mc.current_estimate_mae_A.has_value());
  EXPECT_LT(*mc.current_estimate_mae_A, 0.05);
}
