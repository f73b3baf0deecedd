// The simulated rig itself: events, non-idealities, determinism, accuracy against a much finer
// integration of the same zero-order-hold problem, and a real-time path that does not allocate.
#include "alloc_counter.h"
#include "sim_test_util.h"

#include "maglev/control/open_loop.h"

#include <gtest/gtest.h>

#include <bit>
#include <cstdint>

#include <cmath>
#include <set>
#include <sstream>

using namespace maglev;
using maglev::test::example;
using maglev::test::run;

namespace {

// A cauca ball let go at `gap` with no current: free fall (β is tiny) onto the 8 mm floor.
sim::SimulatedRig drop_rig(double gap, double restitution) {
  sim::NonIdealities ni;
  ni.restitution = restitution;
  control::Vector x0(3);
  x0 << gap, 0.0, 0.0;
  return sim::SimulatedRig(control::make_cauca_lowcost(), ni, x0, 1e-3, 1);
}

}  // namespace

TEST(SimulatedRig, FreeFallHitsTheFloorOnTimeAndBouncesWithRestitution) {
  auto rig = drop_rig(0.005, 0.5);
  rig.start();
  const double h = 0.003, g = 9.81;
  const double t_hit = std::sqrt(2 * h / g);          // 24.73 ms
  const double v_hit = std::sqrt(2 * g * h);           // 0.2426 m/s
  int k = 0;
  while (rig.events().contact_events == 0 && k < 100) {
    rig.apply(0.0);
    ++k;
  }
  EXPECT_EQ(k, static_cast<int>(std::ceil(t_hit / 1e-3)));   // the sample in which it lands
  // Just after the bounce it moves up (negative gap rate) at about e·v_hit less gravity's work.
  const double t_after = k * 1e-3 - t_hit;
  EXPECT_NEAR(rig.true_state()[1], -0.5 * v_hit + g * t_after, 2e-3);
  // Rebounds die out and the ball rests on the floor; the gap never leaves the travel.
  for (int j = 0; j < 2000; ++j) {
    const auto m = rig.apply(0.0);
    ASSERT_LE(m.gap_m, 0.008);
    ASSERT_GE(m.gap_m, 0.001);
  }
  EXPECT_DOUBLE_EQ(rig.true_state()[0], 0.008);
  EXPECT_EQ(rig.true_state()[1], 0.0);
  EXPECT_GT(rig.events().contact_events, 2);
  EXPECT_LT(rig.events().contact_events, 20);
}

TEST(SimulatedRig, FullCurrentPullsTheBallAgainstTheMagnetAndHoldsIt) {
  auto rig = drop_rig(0.008, 0.3);
  rig.start();
  for (int k = 0; k < 500; ++k) rig.apply(1.0);
  EXPECT_DOUBLE_EQ(rig.true_state()[0], 0.001);   // against the upper stop, never past it
  EXPECT_EQ(rig.true_state()[1], 0.0);
  EXPECT_GT(rig.true_state()[2], 0.5);            // the coil current kept rising toward G(1)/R
  // Switching off lets it fall away again.
  for (int k = 0; k < 200; ++k) rig.apply(0.0);
  EXPECT_GT(rig.true_state()[0], 0.001);
}

TEST(SimulatedRig, SameSeedSameTraceAndOtherSeedOtherNoise) {
  auto doc = example("quanser_cori_steps.json");
  doc["duration_s"] = 2;
  doc["plant"]["parameters"] = {{"noise_std_m", 2e-5}};
  doc["plant"]["seed"] = 11;
  const auto a = run(doc), b = run(doc);
  const auto ya = a->col("measured_gap_m"), yb = b->col("measured_gap_m");
  ASSERT_EQ(ya.size(), yb.size());
  for (size_t k = 0; k < ya.size(); ++k) ASSERT_EQ(ya[k], yb[k]) << k;
  doc["plant"]["seed"] = 12;
  const auto c = run(doc);
  EXPECT_NE(c->col("measured_gap_m")[10], ya[10]);
  // The noise has the requested spread: measured − true over the run.
  const auto yt = a->col("gap_m");
  double s2 = 0;
  for (size_t k = 0; k < ya.size(); ++k) s2 += (ya[k] - yt[k]) * (ya[k] - yt[k]);
  EXPECT_NEAR(std::sqrt(s2 / static_cast<double>(ya.size())), 2e-5, 2e-6);
}

TEST(SimulatedRig, Ecp730MeasuresIn80umSteps) {
  const auto r = run(example("ecp_fl.json"));
  for (double y : r->col("measured_gap_m")) {
    const double steps = y / 80e-6;
    ASSERT_NEAR(steps, std::round(steps), 1e-6) << y;
  }
}

TEST(SimulatedRig, StaticFrictionHoldsUntilTheForceExceedsIt) {
  // ecp-730 magnet at 2 cm at rest: it stays stuck for any input within ±F_s of the equilibrium
  // force, and slips (one slip event) once the input exceeds it.
  sim::NonIdealities ni = sim::default_nonidealities("ecp-730");
  ni.quantization_m = 0;
  control::Vector x0(2);
  x0 << 0.02, 0.0;
  auto model = control::make_ecp_730();
  const double u_eq = model->equilibrium(0.02).u;   // 1.582 V holds the weight
  sim::SimulatedRig rig(model->clone(), ni, x0, 1e-3, 1);
  rig.start();
  // F = u/(b (y + a)^4) − m g: u_eq·(1 + 0.19) is 0.19 m g up, below F_s = 0.20 m g.
  for (int k = 0; k < 200; ++k) rig.apply(u_eq * 1.19);
  EXPECT_EQ(rig.true_state()[0], 0.02);
  EXPECT_EQ(rig.events().slip_events, 0);
  for (int k = 0; k < 20; ++k) rig.apply(u_eq * 1.25);
  EXPECT_GT(rig.true_state()[0], 0.02);
  EXPECT_EQ(rig.events().slip_events, 1);
}

// The same zero-order-hold problem integrated with 64 steps per sample instead of one: the
// sampled traces agree to the stated bound for each preset (open loop, so the comparison is of
// the integration alone, and closed loop with the paper's controller).
TEST(SimulatedRigAccuracy, AgreesWithAFinerIntegrationAtTheSamplePoints) {
  struct Case {
    const char* example;
    double duration_s;   // long enough to include motion (the quanser steps start at 5 s)
    double bound_m;
  };
  for (const Case c : {Case{"cauca_pd_table4.json", 3, 1e-8}, Case{"quanser_crem_steps.json", 8, 1e-8},
                       Case{"ecp_fl_switched.json", 3, 1e-8}}) {
    auto doc = example(c.example);
    doc["duration_s"] = c.duration_s;
    const auto coarse = run(doc);
    sim::IntegratorOptions fine;
    fine.steps_per_sample = 64;
    const auto ref = run(doc, fine);
    const auto a = coarse->col("gap_m"), b = ref->col("gap_m");
    double worst = 0;
    for (size_t k = 0; k < a.size(); ++k) worst = std::max(worst, std::abs(a[k] - b[k]));
    EXPECT_LT(worst, c.bound_m) << c.example;
    EXPECT_GT(worst, 0.0) << c.example << ": the runs are identical; the comparison tests nothing";
    std::ostringstream os;
    os << std::scientific << worst;
    RecordProperty(std::string("max_gap_difference_m_") + c.example, os.str());
  }
}

TEST(SimulatedRig, ApplyAllocatesNothing) {
  for (const char* ex : {"cauca_pd_table3.json", "ecp_fl_pi.json", "quanser_cori_steps.json"}) {
    auto doc = example(ex);
    auto e = config::parse_experiment(doc, sim::parse_options());
    auto rig = sim::make_simulated_rig(e);
    control::Loop loop(*rig, *e.controller, *e.reference, 5.0);
    loop.start();
    for (int k = 0; k < 10; ++k) loop.step();   // lazy first-sample work
    const long before = maglev::test::allocations();
    while (loop.step()) {
    }
    EXPECT_EQ(maglev::test::allocations() - before, 0) << ex;
  }
}

TEST(SimulatedRig, RefusesBadArguments) {
  control::Vector x0(3);
  x0 << 0.02, 0, 0;   // outside the cauca travel
  EXPECT_THROW(sim::SimulatedRig(control::make_cauca_lowcost(), {}, x0, 1e-3, 1), control::ParameterError);
  x0 << 0.005, 0, 0;
  sim::NonIdealities ni;
  ni.restitution = 1.0;
  EXPECT_THROW(sim::SimulatedRig(control::make_cauca_lowcost(), ni, x0, 1e-3, 1), control::ParameterError);
  ni = {};
  ni.static_friction_ratio = 0.1;
  ni.coulomb_friction_ratio = 0.2;
  EXPECT_THROW(sim::SimulatedRig(control::make_cauca_lowcost(), ni, x0, 1e-3, 1), control::ParameterError);
}

TEST(SimulatedRigDocument, RefusesBadPlantParameters) {
  auto doc = example("quanser_cori_steps.json");
  doc["plant"]["parameters"] = {{"mass_kg", -0.068}, {"resistance_Ohm", 0.0}, {"noise_std_m", -1}, {"warp", 1}};
  try {
    config::parse_experiment(doc, sim::parse_options());
    FAIL();
  } catch (const config::ConfigError& e) {
    std::set<std::string> paths;
    for (const auto& i : e.issues()) paths.insert(i.path);
    for (const char* p : {"plant.parameters.mass_kg", "plant.parameters.resistance_Ohm",
                          "plant.parameters.noise_std_m", "plant.parameters.warp"})
      EXPECT_TRUE(paths.count(p)) << p << ": " << e.what();
  }
}

// The cost of a sample does not grow with the length of a run: the same number of right-hand
// side evaluations per sample at the start and at the end of a long run.
TEST(SimulatedRig, WorkPerSampleDoesNotGrowWithTheRun) {
  auto doc = example("quanser_crem_steps.json");
  auto e = config::parse_experiment(doc, sim::parse_options());
  auto rig = sim::make_simulated_rig(e);
  control::Loop loop(*rig, *e.controller, *e.reference, 30.0);
  loop.start();
  for (int k = 0; k < 1000; ++k) loop.step();
  const long early = rig->rhs_evaluations();
  for (int k = 0; k < 27000; ++k) loop.step();
  const long mid = rig->rhs_evaluations();
  for (int k = 0; k < 1000; ++k) loop.step();
  const long late = rig->rhs_evaluations() - mid;
  EXPECT_EQ(late, early);
  EXPECT_EQ(early, 4000);   // one RK4 step (4 evaluations) per 1 ms sample
}

// The speed-ups of the simulated rig (root finding only where a root can be, small-vector
// kernels) change no bit of any trace, contacts found right after root-free samples included.
TEST(SimulatedRig, SpeedUpsLeaveTracesBitIdentical) {
  for (const char* ex : {"cauca_pd_table2.json", "cauca_pd_table3.json", "ecp_fl_pi.json",
                         "ecp_fl_switched_sine_0p1Hz.json", "quanser_cori_steps.json"}) {
    for (int steps : {1, 4}) {
      const auto doc = example(ex);
      sim::IntegratorOptions fast;
      fast.steps_per_sample = steps;
      sim::IntegratorOptions plain = fast;
      plain.root_free_first = false;
      plain.small_vector_kernels = false;
      const auto a = run(doc, fast), b = run(doc, plain);
      const auto& ta = a->loop->trace();
      const auto& tb = b->loop->trace();
      ASSERT_EQ(ta.columns(), tb.columns());
      ASSERT_EQ(ta.rows(), tb.rows());
      for (size_t c = 0; c < ta.columns(); ++c) {
        const auto x = ta.column(c), y = tb.column(c);
        for (size_t k = 0; k < x.size(); ++k)
          ASSERT_EQ(std::bit_cast<std::uint64_t>(x[k]), std::bit_cast<std::uint64_t>(y[k]))
              << ex << ", " << steps << " steps/sample, " << ta.column_names()[c] << ", row " << k;
      }
      EXPECT_EQ(a->metrics.contact_events, b->metrics.contact_events) << ex;
      EXPECT_EQ(a->metrics.slip_events, b->metrics.slip_events) << ex;
    }
  }
}
