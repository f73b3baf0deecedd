// Every "what a correct simulation shows" statement of PLANTS.md, on the example documents
// of examples/ run on the simulated rig.
#include "sim_test_util.h"

#include <gtest/gtest.h>

using maglev::test::example;
using maglev::test::run;
using json = maglev::config::json;

// cauca-lowcost: Table 4, Ts = 1 ms, no noise, from rest on the 8 mm floor, r = 5 mm: rises and
// settles within about 1 s at 5.0 ± 0.1 mm.
TEST(PaperCauca, Table4LevitatesAndSettlesWithinAboutOneSecond) {
  const auto r = run(example("cauca_pd_table4.json"));
  EXPECT_LT(r->worst_after("gap_m", 0.005, 1.0), 1e-4);
  EXPECT_LT(r->metrics.settling_time_s, 1.0);
  EXPECT_EQ(r->metrics.contact_events, 0);
}

// Table 3 does not levitate: it swings between the stops at 1 mm and 8 mm, again and again.
TEST(PaperCauca, Table3SwingsBetweenTheStops) {
  const auto r = run(example("cauca_pd_table3.json"));
  EXPECT_GT(r->metrics.contact_events, 10);
  const auto y = r->col("gap_m");
  EXPECT_DOUBLE_EQ(*std::min_element(y.begin(), y.end()), 0.001);
  EXPECT_DOUBLE_EQ(*std::max_element(y.begin(), y.end()), 0.008);
  // Still hitting them at the end: count contacts in the last two seconds from the trace.
  const auto t = r->col("t_s");
  int late = 0;
  for (size_t k = 1; k < y.size(); ++k)
    if (t[k] > 2.0 && (y[k] == 0.001 || y[k] == 0.008) && y[k - 1] != y[k]) ++late;
  EXPECT_GT(late, 2);
}

// Sample time and derivative filtering matter: Ts = 3 ms, or a 1 ms filter on de/dt, loses it.
TEST(PaperCauca, Table4LosesTheBallAt3msOrWithA1msDerivativeFilter) {
  auto slow = example("cauca_pd_table4.json");
  slow["sample_time_s"] = 0.003;
  EXPECT_GT(run(slow)->worst_after("gap_m", 0.005, 1.0), 1e-3);
  auto filtered = example("cauca_pd_table4.json");
  filtered["controller"]["parameters"] = {{"derivative_filter_s", 0.001}};
  EXPECT_GT(run(filtered)->worst_after("gap_m", 0.005, 1.0), 1e-3);
}

// ecp-730 (friction as in PLANTS.md, 2 cm setpoint from 0.5 cm at rest, 1 ms):
// FL alone settles with a steady-state error of about 2 mm.
TEST(PaperEcp, FeedbackLinearizationAloneStopsAbout2mmShort) {
  const auto r = run(example("ecp_fl.json"));
  EXPECT_NEAR(r->metrics.steady_state_error_m, 2e-3, 0.5e-3);
}

// FL + PI reaches the setpoint but keeps hunting: sticks and slips again and again.
TEST(PaperEcp, FlPiHuntsWithManySlips) {
  const auto r = run(example("ecp_fl_pi.json"));
  EXPECT_GT(r->metrics.slip_events, 5);
  // It does reach the setpoint (within the 80 µm sensor resolution) again and again.
  const auto y = r->col("gap_m");
  int visits = 0;
  for (size_t k = 1; k < y.size(); ++k)
    if (std::abs(y[k] - 0.02) < 80e-6 && std::abs(y[k - 1] - 0.02) >= 80e-6) ++visits;
  EXPECT_GT(visits, 3);
  // And slips late in the run too (hunting, not a transient).
  const auto t = r->col("t_s");
  const auto v = r->col("velocity_m_per_s");
  int late_moves = 0;
  for (size_t k = 1; k < v.size(); ++k)
    if (t[k] > 8.0 && v[k] != 0.0 && v[k - 1] == 0.0) ++late_moves;
  EXPECT_GT(late_moves, 2);
}

// The switched controller ends with no further slips and |e| < 120 µm.
TEST(PaperEcp, SwitchedControllerEndsStillWithin120um) {
  const auto r = run(example("ecp_fl_switched.json"));
  EXPECT_LT(r->worst_after("gap_m", 0.02, 10.0), 120e-6);
  const auto t = r->col("t_s");
  const auto v = r->col("velocity_m_per_s");
  for (size_t k = 0; k < v.size(); ++k) {
    if (t[k] > 5.0) {
      ASSERT_EQ(v[k], 0.0) << "moving again at t = " << t[k];
    }
  }
}

// quanser-maglev (no noise; steps +1 mm at 5 s, -1 mm at 15 s, 0 at 25 s; the sine for 80 s).
// The paper's designs read with the position in mm (`cori`, `crem`; PLANTS.md, "Which units the
// paper's weights are in"): CORi tracks, steps MAE 0.055 mm and sine 0.041 mm; with the true Km
// 10 % above the model CORi keeps about 0.06 mm while CREM grows to 0.22 mm (Table III's order).
TEST(PaperQuanser, TheMmDesignsTrackAndModelErrorPutsCoriAhead) {
  EXPECT_NEAR(run(example("quanser_cori_steps.json"))->metrics.mae_m, 0.055e-3, 0.01e-3);
  EXPECT_NEAR(run(example("quanser_cori_sine.json"))->metrics.mae_m, 0.041e-3, 0.01e-3);
  EXPECT_LT(run(example("quanser_crem_steps.json"))->metrics.mae_m, 0.02e-3);   // exact feed-forward
  EXPECT_LT(run(example("quanser_crem_sine.json"))->metrics.mae_m, 0.02e-3);
  for (const char* ref : {"steps", "sine"}) {
    const auto crem = run(example(std::string("quanser_crem_") + ref + "_km110.json"));
    const auto cori = run(example(std::string("quanser_cori_") + ref + "_km110.json"));
    EXPECT_NEAR(cori->metrics.mae_m, 0.06e-3, 0.02e-3) << ref;
    EXPECT_NEAR(crem->metrics.mae_m, 0.22e-3, 0.03e-3) << ref;
    EXPECT_GT(crem->metrics.mae_m, 3 * cori->metrics.mae_m) << ref << ": CORi ahead by about 4x";
    EXPECT_EQ(cori->metrics.contact_events + crem->metrics.contact_events, 0) << ref;
  }
}

// CORi (mm) follows the +1 mm step at 5 s within its settling time: its slowest closed-loop
// pole is -3.33 rad/s, so 2 % settling is 4 / 3.33 = 1.2 s; from 6.5 s on the gap stays within
// 0.02 mm of the new setpoint until the next step at 15 s.
TEST(PaperQuanser, CoriFollowsAOneMillimetreStepWithinItsSettlingTime) {
  const auto r = run(example("quanser_cori_steps.json"));
  const auto t = r->col("t_s");
  const auto y = r->col("gap_m");
  const auto ref = r->col("reference_m");
  double worst = 0, before = 0;
  for (std::size_t k = 0; k < t.size(); ++k) {
    if (t[k] >= 6.5 && t[k] < 15.0) worst = std::max(worst, std::abs(y[k] - ref[k]));
    if (t[k] >= 4.0 && t[k] < 5.0) before = ref[k];
  }
  ASSERT_GT(t.size(), 15000u);
  EXPECT_NEAR(ref[static_cast<std::size_t>(10.0 / 0.001)] - before, 0.001, 1e-9) << "the step is +1 mm";
  EXPECT_LT(worst, 0.02e-3);
}

// The literal SI reading (`cori-si`, `crem-si`; PLANTS.md): CORi's integral pole is about
// -0.03 rad/s, so it tracks with a position MAE of roughly 0.6-0.7 mm; CREM (form b) is almost
// exact, MAE near 0.01 mm; with the true Km 10 % above the model the order flips: CREM's MAE
// grows to about 1.7 mm while CORi stays below 1 mm.
json si(json doc) {
  doc["controller"]["from_paper"] = doc["controller"]["from_paper"].get<std::string>() + "-si";
  return doc;
}

TEST(PaperQuanser, TheSiReadingBarelyTracksAndFlipsUnderModelError) {
  EXPECT_NEAR(run(si(example("quanser_cori_steps.json")))->metrics.mae_m, 0.65e-3, 0.1e-3);
  EXPECT_NEAR(run(si(example("quanser_cori_sine.json")))->metrics.mae_m, 0.65e-3, 0.1e-3);
  EXPECT_LT(run(si(example("quanser_crem_steps.json")))->metrics.mae_m, 0.03e-3);
  EXPECT_LT(run(si(example("quanser_crem_sine.json")))->metrics.mae_m, 0.03e-3);
  for (const char* ref : {"steps", "sine"}) {
    const auto crem = run(si(example(std::string("quanser_crem_") + ref + "_km110.json")));
    const auto cori = run(si(example(std::string("quanser_cori_") + ref + "_km110.json")));
    EXPECT_NEAR(crem->metrics.mae_m, 1.7e-3, 0.2e-3) << ref;
    EXPECT_LT(cori->metrics.mae_m, 1e-3) << ref;
    EXPECT_LT(cori->metrics.mae_m, crem->metrics.mae_m) << ref;
    EXPECT_EQ(cori->metrics.contact_events + crem->metrics.contact_events, 0) << ref;
  }
}

// The observer's current estimate is reported against the true current.
TEST(PaperQuanser, CoriReportsItsCurrentEstimateError) {
  const auto r = run(example("quanser_cori_steps.json"));
  ASSERT_TRUE(r->metrics.current_estimate_mae_A.has_value());
  EXPECT_LT(*r->metrics.current_estimate_mae_A, 0.05);
}

// PLANTS.md, quanser-maglev: the paper's design loses the ball in simulation once white sensor
// noise passes roughly 0.1 mm standard deviation at 1 kHz. Checked on either side of it.
TEST(PaperQuanser, CoriToleratesSmallNoiseAndLosesTheBallWithLarge) {
  auto doc = si(example("quanser_cori_steps.json"));   // the reading PLANTS.md measured it with
  doc["duration_s"] = 10;
  doc["plant"]["seed"] = 5;
  doc["plant"]["parameters"] = {{"noise_std_m", 0.03e-3}};
  EXPECT_EQ(run(doc)->metrics.contact_events, 0);
  doc["plant"]["parameters"] = {{"noise_std_m", 0.3e-3}};
  EXPECT_GT(run(doc)->metrics.contact_events, 0);
}
