// The grading engine: rubrics whose outcome is known from PLANTS.md (tests/sim checks the runs
// themselves), refusals naming the field, the student view, and batches across threads.
#include "test_paths.h"
#include "maglev/grading/batch.h"

#include <gtest/gtest.h>

#include <fstream>
#include <mutex>
#include <string>

using namespace maglev::grading;

namespace {

json example(const std::string& name) {
  std::ifstream f(std::string(MAGLEV_SOURCE_DIR) + "/examples/" + name);
  return json::parse(f);
}
json table(int n) { return example("cauca_pd_table" + std::to_string(n) + ".json")["controller"]; }

// cauca-lowcost from rest on the 8 mm floor to 5 mm, as examples/cauca_pd_table*.json, 3 s.
json spec(json hidden = json::array()) {
  return {{"name", "levitate from the floor"},
          {"preset", "cauca-lowcost"},
          {"plant", {{"initial_state", {{"gap_m", 0.008}}}}},
          {"reference", {{"type", "constant"}, {"value_m", 0.005}}},
          {"duration_s", 3},
          {"allowed_controller_types", {"pd", "pid"}},
          {"rubric", json::array({
              {{"metric", "settling_time_s"}, {"comparison", "at_most"}, {"bound", 1.0}, {"points", 30}},
              {{"metric", "overshoot_pct"}, {"comparison", "at_most"}, {"bound", 10}, {"points", 20}},
              {{"metric", "steady_state_error_m"}, {"comparison", "abs_at_most"}, {"bound", 1e-4}, {"points", 50}}})},
          {"hidden_plants", hidden}};
}

// One hidden plant that Table 4 rides out (the coil's inductance varied) and two where it loses
// the ball: the coil's resistance 17 % low (seed 1 draws U = −0.56), and 30 µm of sensor noise.
json hidden_plants() {
  return json::array({{{"name", "coil L"}, {"seed", 1}, {"variations", {{"inductance_L1_H", 0.3}}}},
                      {{"name", "coil R"}, {"seed", 1}, {"variations", {{"resistance_Ohm", 0.3}}}},
                      {{"name", "noisy"}, {"seed", 3}, {"parameters", {{"noise_std_m", 3e-5}}}}});
}

const CriterionResult& criterion(const PlantGrade& p, const std::string& metric) {
  for (const auto& c : p.criteria)
    if (c.criterion.metric == metric) return c;
  throw std::runtime_error("no criterion " + metric);
}

bool has_issue(const GradingError& e, const std::string& path, const std::string& in_message = "") {
  for (const auto& i : e.issues())
    if (i.path == path && i.message.find(in_message) != std::string::npos) return true;
  return false;
}

GradingError refusal_of_spec(const json& s) {
  try {
    parse_assignment(s);
  } catch (const GradingError& e) {
    return e;
  }
  ADD_FAILURE() << "spec accepted: " << s.dump();
  return GradingError(GradingError::Kind::assignment, {});
}

GradingError refusal_of_submission(const Assignment& a, const json& submission) {
  try {
    grade(a, submission);
  } catch (const GradingError& e) {
    return e;
  }
  ADD_FAILURE() << "submission accepted: " << submission.dump();
  return GradingError(GradingError::Kind::submission, {});
}

}  // namespace

// Issue 7: the paper's Table 4 PD passes the settling criterion that Table 3's fails (Table 3
// swings between the stops: the ball is lost, so it earns nothing, and the grade says why).
TEST(Grading, Table4PassesTheSettlingCriterionThatTable3Fails) {
  const auto a = parse_assignment(spec());
  ASSERT_EQ(a.plant_count(), 1u);
  const Grade g4 = grade(a, table(4));
  const Grade g3 = grade(a, table(3));

  const auto& s4 = criterion(g4.plants[0], "settling_time_s");
  ASSERT_TRUE(s4.value.has_value());
  EXPECT_LT(*s4.value, 1.0);
  EXPECT_TRUE(s4.passed);
  EXPECT_EQ(s4.points_earned, 30);
  EXPECT_TRUE(g4.plants[0].passed);
  EXPECT_EQ(g4.points_earned, 100);
  EXPECT_EQ(g4.max_points, 100);
  EXPECT_TRUE(g4.plants[0].reasons.empty()) << g4.plants[0].reasons[0];

  const auto& s3 = criterion(g3.plants[0], "settling_time_s");
  EXPECT_FALSE(s3.passed);
  EXPECT_EQ(s3.points_earned, 0);
  EXPECT_TRUE(g3.plants[0].ball_lost);
  EXPECT_GT(g3.plants[0].contact_events, 10);
  EXPECT_NE(s3.reason.find("ball lost"), std::string::npos) << s3.reason;
  ASSERT_FALSE(g3.plants[0].reasons.empty());
  EXPECT_EQ(g3.plants[0].reasons[0].rfind("ball lost: " + std::to_string(g3.plants[0].contact_events) + " contact events", 0), 0u)
      << g3.plants[0].reasons[0];
  EXPECT_EQ(g3.points_earned, 0);
  EXPECT_EQ(g3.plants_passed, 0);
}

// A criterion that passes only by its bound: Table 4's settling time fails a tighter bound, and
// at_least flips the outcome (the comparison is really applied, not just recorded).
TEST(Grading, TheBoundAndTheComparisonDecide) {
  auto s = spec();
  s["rubric"] = json::array({{{"metric", "settling_time_s"}, {"comparison", "at_most"}, {"bound", 0.5}, {"points", 10}},
                             {{"metric", "settling_time_s"}, {"comparison", "at_least"}, {"bound", 0.5}, {"points", 5}},
                             {{"metric", "contact_events"}, {"comparison", "at_most"}, {"bound", 0}, {"points", 1}}});
  const Grade g = grade(parse_assignment(s), table(4));
  const auto& p = g.plants[0];
  EXPECT_FALSE(p.criteria[0].passed);
  EXPECT_NE(p.criteria[0].reason.find("must be at most 0.5"), std::string::npos) << p.criteria[0].reason;
  EXPECT_TRUE(p.criteria[1].passed);
  EXPECT_TRUE(p.criteria[2].passed);
  EXPECT_EQ(p.points_earned, 6);
  EXPECT_FALSE(p.passed);
}

// Issue 7: a controller that loses the ball on a hidden variant loses those points, and the
// grade says why; the grade is the mean over the plants.
TEST(Grading, LosingTheBallOnAHiddenPlantLosesItsPointsAndSaysWhy) {
  const auto a = parse_assignment(spec(hidden_plants()));
  ASSERT_EQ(a.plant_count(), 4u);
  const Grade g = grade(a, table(4));
  ASSERT_EQ(g.plants.size(), 4u);
  EXPECT_EQ(g.plants[0].name, "nominal");
  EXPECT_FALSE(g.plants[0].hidden);

  const auto& kept = g.plants[1];
  EXPECT_EQ(kept.name, "coil L");
  EXPECT_TRUE(kept.hidden);
  EXPECT_FALSE(kept.ball_lost);
  EXPECT_EQ(kept.points_earned, 100);

  for (size_t k : {2u, 3u}) {
    const auto& lost = g.plants[k];
    EXPECT_TRUE(lost.ball_lost) << lost.name;
    EXPECT_GT(lost.contact_events, 0) << lost.name;
    EXPECT_EQ(lost.points_earned, 0) << lost.name;
    EXPECT_FALSE(lost.passed);
    ASSERT_FALSE(lost.reasons.empty()) << lost.name;
    EXPECT_EQ(lost.reasons[0], "ball lost: " + std::to_string(lost.contact_events) +
                                   " contact events with the travel limits (none tolerated)");
    for (const auto& c : lost.criteria) {
      EXPECT_EQ(c.points_earned, 0);
      EXPECT_EQ(c.reason.rfind("ball lost (" + std::to_string(lost.contact_events) + " contact events)", 0), 0u) << c.reason;
    }
  }
  // The varied parameter is the one drawn from the seed, within the spread, and recorded.
  const double R = g.plants[2].plant["varied"]["resistance_Ohm"].get<double>();
  EXPECT_LT(R, 11.3);
  EXPECT_GE(R, 11.3 * 0.7);
  EXPECT_EQ(g.plants[2].plant["parameters"], json::object());
  EXPECT_EQ(g.plants[3].plant["parameters"]["noise_std_m"], 3e-5);

  EXPECT_DOUBLE_EQ(g.points_earned, (100.0 + 100.0 + 0 + 0) / 4);
  EXPECT_EQ(g.plants_passed, 2);
  EXPECT_EQ(g.software_version, MAGLEV_VERSION_FOR_TESTS);
  EXPECT_EQ(to_json(g)["software_version"], MAGLEV_VERSION_FOR_TESTS);
  // The expanded controller is recorded, with the paper's parameters explicit.
  EXPECT_EQ(g.controller["parameters"]["Kp"], -0.643);

  // Tolerating the contacts makes the same run count as kept: the criteria are then scored on
  // their values (and fail: the ball ends on the floor, 3 mm from the reference).
  auto tolerant = spec(hidden_plants());
  tolerant["max_contact_events"] = 1000;
  const Grade t = grade(parse_assignment(tolerant), table(4));
  EXPECT_FALSE(t.plants[3].ball_lost);
  EXPECT_FALSE(criterion(t.plants[3], "steady_state_error_m").passed);
  EXPECT_NE(criterion(t.plants[3], "steady_state_error_m").reason.find("|value| must be at most"), std::string::npos);
}

// A criterion whose metric is undefined earns 0 with the cause: the amplifier 17 % weak
// (seed 1) never lifts the ball off the floor: no contact, but no settling either.
TEST(Grading, AnUndefinedMetricEarnsNothingWithItsCause) {
  const auto a = parse_assignment(spec(json::array({{{"seed", 1}, {"variations", {{"amplifier_gain_V", 0.3}}}}})));
  const Grade g = grade(a, table(4));
  const auto& p = g.plants[1];
  EXPECT_EQ(p.name, "hidden-1");
  EXPECT_FALSE(p.ball_lost);
  const auto& s = criterion(p, "settling_time_s");
  EXPECT_FALSE(s.value.has_value());
  EXPECT_EQ(s.points_earned, 0);
  EXPECT_EQ(s.reason, "undefined: did not settle (the gap ends outside the 2 % band)");
  EXPECT_NE(std::find(p.reasons.begin(), p.reasons.end(), "did not settle within the 2 % band"), p.reasons.end());
  EXPECT_TRUE(to_json(g)["plants"][1]["criteria"][0]["value"].is_null());
}

TEST(Grading, AWholeExperimentDocumentIsGradedByItsController) {
  const auto a = parse_assignment(spec(hidden_plants()));
  auto doc = example("cauca_pd_table4.json");
  doc["duration_s"] = 0.5;          // the assignment fixes the experiment: ignored
  doc["sample_time_s"] = 0.003;     // (Table 4 would lose the ball at 3 ms)
  EXPECT_EQ(to_json(grade(a, doc)).dump(), to_json(grade(a, table(4))).dump());
}

TEST(Grading, RefusesAControllerTypeTheAssignmentDoesNotAllow) {
  auto s = spec();
  s["allowed_controller_types"] = {"pid", "transfer-function"};
  const auto a = parse_assignment(s);
  const auto e = refusal_of_submission(a, table(4));
  EXPECT_EQ(e.kind(), GradingError::Kind::submission);
  EXPECT_TRUE(has_issue(e, "controller.type", "is not allowed by this assignment (allowed: pid, transfer-function)")) << e.what();
  EXPECT_EQ(e.to_json()["issues"][0]["value"], "pd");
}

TEST(Grading, RefusesABadSubmissionNamingTheField) {
  const auto a = parse_assignment(spec());
  EXPECT_TRUE(has_issue(refusal_of_submission(a, {{"type", "pd"}, {"parameters", {{"Kp", "fast"}}}}),
                        "controller.parameters.Kp", "finite number"));
  auto other = example("quanser_cori_steps.json");
  other["controller"] = table(4);
  EXPECT_TRUE(has_issue(refusal_of_submission(a, other), "plant.preset", "cauca-lowcost"));
  EXPECT_TRUE(has_issue(refusal_of_submission(a, {{"from_paper", "table-4"}}), "controller.type", "is required"));
  EXPECT_TRUE(has_issue(refusal_of_submission(a, json::array()), "(submission)"));
}

TEST(AssignmentSpec, RefusesEveryBadFieldByItsPath) {
  auto s = spec(json::array({{{"seed", 1}, {"variations", {{"mass_kg", 0.9}}}},
                             {{"seed", 2}, {"variations", {{"bogus", 0.1}}}},
                             {{"variations", {{"mass_kg", 0.1}}}},
                             {{"seed", 4}, {"parameters", {{"noise_std_m", -1}}}}}));
  s["rubric"][0]["metric"] = "settle_time";
  s["rubric"][1]["comparison"] = "below";
  s["rubric"][2].erase("bound");
  s["rubric"].push_back({{"metric", "mae_m"}, {"comparison", "at_most"}, {"bound", 1e-3}, {"points", -5}});
  s["allowed_controller_types"] = {"pd", "magic"};
  s["duration_s"] = -1;
  s["plant"]["preset"] = "ecp-730";
  s["deadline"] = "tomorrow";
  const auto e = refusal_of_spec(s);
  EXPECT_EQ(e.kind(), GradingError::Kind::assignment);
  EXPECT_EQ(std::string(e.what()).rfind("assignment spec refused (", 0), 0u) << e.what();
  EXPECT_TRUE(has_issue(e, "rubric[0].metric", "must be one of command_rms, contact_events")) << e.what();
  EXPECT_TRUE(has_issue(e, "rubric[1].comparison", "must be one of at_most, at_least, abs_at_most")) << e.what();
  EXPECT_TRUE(has_issue(e, "rubric[2].bound", "is required")) << e.what();
  EXPECT_TRUE(has_issue(e, "rubric[3].points", ">= 0")) << e.what();
  EXPECT_TRUE(has_issue(e, "hidden_plants[0].variations.mass_kg", "[0, 0.5]")) << e.what();
  EXPECT_TRUE(has_issue(e, "hidden_plants[1].variations.bogus", "unknown parameter")) << e.what();
  EXPECT_TRUE(has_issue(e, "hidden_plants[2].seed", "is required")) << e.what();
  EXPECT_TRUE(has_issue(e, "hidden_plants[3].parameters.noise_std_m")) << e.what();
  EXPECT_TRUE(has_issue(e, "allowed_controller_types[1]", "must be one of pd, pid")) << e.what();
  EXPECT_TRUE(has_issue(e, "duration_s")) << e.what();
  EXPECT_TRUE(has_issue(e, "plant.preset", "unknown field")) << e.what();
  EXPECT_TRUE(has_issue(e, "deadline", "unknown field")) << e.what();
  EXPECT_EQ(e.issues().size(), 12u) << e.what();
}

TEST(AssignmentSpec, RefusesMissingPartsAndMetricsTheReferenceNeverDefines) {
  const auto e = refusal_of_spec({{"preset", "quanser-maglev"}});
  for (const char* path : {"reference", "duration_s", "allowed_controller_types", "rubric"})
    EXPECT_TRUE(has_issue(e, path, "is required")) << path << ": " << e.what();
  EXPECT_TRUE(has_issue(refusal_of_spec({{"preset", "maglev-9000"}}), "preset", "must be one of cauca-lowcost"));

  auto sine = spec();
  sine["reference"] = {{"type", "sine"}, {"amplitude_m", 0.001}, {"period_s", 2}};
  EXPECT_TRUE(has_issue(refusal_of_spec(sine), "rubric[0].metric", "is never defined with a sine reference"));
  auto bad_ref = spec();
  bad_ref["reference"]["value_m"] = "5 mm";
  EXPECT_TRUE(has_issue(refusal_of_spec(bad_ref), "reference.value_m"));
  auto twice = spec(json::array({{{"name", "a"}, {"seed", 1}}, {{"name", "a"}, {"seed", 2}}}));
  EXPECT_TRUE(has_issue(refusal_of_spec(twice), "hidden_plants[1].name", "unique"));
  auto nominal_bad = spec(json::array({{{"seed", 1}}}));
  nominal_bad["plant"]["parameters"] = {{"mass_kg", -1}};
  const auto n = refusal_of_spec(nominal_bad);
  EXPECT_TRUE(has_issue(n, "plant.parameters.mass_kg")) << n.what();
  EXPECT_EQ(n.issues().size(), 1u) << "reported once, not again per hidden plant: " << n.what();
}

TEST(AssignmentSpec, TheExpandedSpecMakesDefaultsExplicit) {
  const auto a = parse_assignment(spec(hidden_plants()));
  EXPECT_EQ(a.spec["sample_time_s"], 0.001);
  EXPECT_EQ(a.spec["max_contact_events"], 0);
  EXPECT_EQ(a.spec["hidden_plants"][1]["name"], "coil R");
  EXPECT_EQ(a.hidden_plants[1].varied.size(), 1u);
  EXPECT_LT(a.hidden_plants[1].varied["resistance_Ohm"].get<double>(), 11.3);
  EXPECT_EQ(a.max_points(), 100);
  // The expanded spec is itself a valid spec giving the same assignment.
  EXPECT_EQ(parse_assignment(a.spec).spec, a.spec);
}

// Students see the nominal breakdown and, for hidden plants, only a count and a pass summary.
TEST(StudentView, ShowsTheNominalBreakdownAndHidesTheHiddenPlants) {
  const auto a = parse_assignment(spec(hidden_plants()));
  const Grade g = grade(a, table(4));
  const json full = to_json(g);
  const json view = student_view(g);
  const std::string text = view.dump();

  // What the instructor sees and the student must not (checked present in the full grade, so
  // that the test fails if the names were wrong).
  const std::string contacts = "\"contact_events\":" + std::to_string(g.plants[2].contact_events);
  for (const std::string& secret : std::vector<std::string>{"resistance_Ohm", "inductance_L1_H", "noise_std_m", "\"seed\"",
                                                            "variations", "varied", "coil R", "coil L", "noisy",
                                                            "initial_state", contacts}) {
    EXPECT_NE(full.dump().find(secret), std::string::npos) << secret;
    EXPECT_EQ(text.find(secret), std::string::npos) << secret << " in " << text;
  }
  EXPECT_EQ(view["hidden_plants"]["count"], 3);
  EXPECT_EQ(view["hidden_plants"]["passed"], 1);
  EXPECT_EQ(view["hidden_plants"]["ball_lost"], 2);
  EXPECT_EQ(view["hidden_plants"]["summary"], "passed on 1 of 3 hidden plants; ball lost on 2");
  EXPECT_EQ(view["hidden_plants"]["criteria"][0]["metric"], "settling_time_s");
  EXPECT_EQ(view["hidden_plants"]["criteria"][0]["passed_on"], 1);
  EXPECT_EQ(view["nominal"]["criteria"].size(), 3u);
  EXPECT_EQ(view["nominal"]["criteria"][0]["value"], full["plants"][0]["criteria"][0]["value"]);
  EXPECT_EQ(view["nominal"]["points_earned"], 100);
  EXPECT_EQ(view["points_earned"], 50);
  EXPECT_EQ(view["software_version"], MAGLEV_VERSION_FOR_TESTS);
}

// Batches: the same result with 1 and 2 threads (and as graded one by one), refusals as entries,
// and a progress callback that counts every run up to the total.
TEST(Batch, TheSameResultWithOneAndTwoThreads) {
  auto s = spec(json::array({{{"seed", 7}, {"parameters", {{"noise_std_m", 1e-5}}}, {"variations", {{"mass_kg", 0.1}}}},
                             {{"seed", 8}, {"parameters", {{"noise_std_m", 1e-5}}}, {"variations", {{"mass_kg", 0.1}}}},
                             {{"seed", 1}, {"variations", {{"resistance_Ohm", 0.3}}}}}));
  s["duration_s"] = 1.5;
  const auto a = parse_assignment(s);
  std::vector<json> subs{table(4), table(3), {{"type", "state-feedback"}}, table(2),
                         {{"type", "pd"}, {"from_paper", "table-4"}, {"parameters", {{"Kp", -0.6}}}}};

  std::vector<std::pair<size_t, size_t>> calls;
  std::mutex m;
  BatchOptions one{1, [&](size_t done, size_t total) { std::lock_guard<std::mutex> l(m); calls.emplace_back(done, total); }};
  const auto b1 = grade_batch(a, subs, one);
  ASSERT_EQ(calls.size(), 16u);   // 4 accepted submissions × 4 plants
  for (size_t k = 0; k < calls.size(); ++k) EXPECT_EQ(calls[k], std::make_pair(k + 1, size_t{16}));

  calls.clear();
  BatchOptions two = one;
  two.threads = 2;
  const auto b2 = grade_batch(a, subs, two);
  ASSERT_EQ(calls.size(), 16u);
  for (size_t k = 0; k < calls.size(); ++k) EXPECT_EQ(calls[k].first, k + 1);

  EXPECT_EQ(to_json(b1).dump(), to_json(b2).dump());
  ASSERT_EQ(b1.size(), subs.size());
  EXPECT_FALSE(b1[2].grade.has_value());
  EXPECT_EQ(b1[2].error["issues"][0]["path"], "controller.type");
  for (size_t k : {0u, 1u, 3u, 4u}) {
    ASSERT_TRUE(b1[k].grade.has_value()) << k;
    EXPECT_EQ(to_json(*b1[k].grade).dump(), to_json(grade(a, subs[k])).dump()) << k;
  }
  // The noise seeds matter: the two noisy plants differ, so equal results are not vacuous.
  EXPECT_NE(b1[0].grade->plants[1].metrics["error_std_m"], b1[0].grade->plants[2].metrics["error_std_m"]);
  EXPECT_GT(b1[0].grade->points_earned, b1[1].grade->points_earned);
}
