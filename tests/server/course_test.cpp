// Courses, assignments and automatic grading through the API (issue 7), by App::handle without
// sockets: known outcomes (the paper's Table 4 PD passes what Table 3's fails, a ball lost on a
// hidden plant), regrade with history, overrides, refusals, job progress, the gradebook export,
// a restart with a queued job, and the access rules tried route by route.
#include "lab_client.h"
#include "postgresql.h"

#include "maglev/server/api.h"
#include "maglev/server/auth.h"
#include "maglev/server/course_store.h"
#include "maglev/server/grading_jobs.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <set>
#include <tuple>

using namespace maglev::server;
using nlohmann::json;

namespace {

json read_example(const std::string& name) {
  std::ifstream in(std::string(MAGLEV_SOURCE_DIR) + "/examples/" + name);
  return json::parse(in);
}
json table(int n) { return read_example("cauca_pd_table" + std::to_string(n) + ".json")["controller"]; }

// As tests/grading: cauca-lowcost from the 8 mm floor to 5 mm, 3 s.
json spec(json hidden = json::array(), double settling_bound = 1.0) {
  return {{"name", "levitate from the floor"},
          {"preset", "cauca-lowcost"},
          {"plant", {{"initial_state", {{"gap_m", 0.008}}}}},
          {"reference", {{"type", "constant"}, {"value_m", 0.005}}},
          {"duration_s", 3},
          {"allowed_controller_types", {"pd", "pid"}},
          {"rubric", json::array({
              {{"metric", "settling_time_s"}, {"comparison", "at_most"}, {"bound", settling_bound}, {"points", 30}},
              {{"metric", "overshoot_pct"}, {"comparison", "at_most"}, {"bound", 10}, {"points", 20}},
              {{"metric", "steady_state_error_m"}, {"comparison", "abs_at_most"}, {"bound", 1e-4}, {"points", 50}}})},
          {"hidden_plants", hidden}};
}

// tests/grading's hidden plants under names no student response may contain: Table 4 rides out
// the first and loses the ball on the other two.
json hidden_plants() {
  return json::array({{{"name", "secret-coil-L"}, {"seed", 1}, {"variations", {{"inductance_L1_H", 0.3}}}},
                      {{"name", "secret-coil-R"}, {"seed", 1}, {"variations", {{"resistance_Ohm", 0.3}}}},
                      {{"name", "secret-noisy"}, {"seed", 3}, {"parameters", {{"noise_std_m", 3e-5}}}}});
}
const std::vector<std::string> kHiddenWords = {"secret-coil-L", "secret-coil-R", "secret-noisy", "inductance_L1_H",
                                               "resistance_Ohm", "noise_std_m", "varied"};

struct Reply {
  int status = 0;
  std::string body;
  std::string content_type;
  json js() const { return json::parse(body, nullptr, false); }
};

// A lab server without sockets: store (a file, so that it can be reopened), sessions, App, and
// the grading job runner (started on demand).
class Lab {
 public:
  explicit Lab(lab_test::Engine engine) {
    char tmpl[] = "/tmp/maglev-course-test-XXXXXX";
    dir_ = mkdtemp(tmpl);
    database_.emplace(engine, dir_ + "/lab.sqlite");
    options_.database = database_->database();
    options_.migrations = lab_test::migrations_dir();
    options_.password_cost = "minimal";
    options_.demo_accounts = false;
    options_.web_root = dir_ + "/web";
    open();
  }
  ~Lab() {
    close();
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  void open() {
    store_ = open_store(options_.database, options_.migrations);
    sessions_ = std::make_unique<SessionManager>(*store_, options_, metrics_);
    app_ = std::make_unique<App>(*store_, *sessions_, options_, metrics_);
  }
  void close() {
    jobs_.reset();
    app_.reset();
    sessions_.reset();
    store_.reset();
  }
  // Starts the job runner (2 threads); returns how many jobs it queued again.
  int start_jobs() {
    jobs_ = std::make_unique<GradingJobs>(*store_, 2);
    app_->set_grading_jobs(jobs_.get());
    return jobs_->start();
  }
  void wait_jobs() { ASSERT_TRUE(jobs_->wait_idle(std::chrono::seconds(120))) << "grading jobs did not finish"; }

  // A user with a Bearer token; returns the token.
  std::string user(const std::string& name, Role role) {
    const auto id = store_->create_user(name, role, "x", 0);
    ids[name] = id;
    const std::string token = new_token();
    store_->create_token(token_hash(token), {id, "api", std::int64_t{1} << 50});
    return token;
  }
  std::map<std::string, std::int64_t> ids;

  Reply call(const std::string& token, http::verb method, const std::string& target, const json& body = nullptr) {
    Request req{method, target, 11};
    req.set(http::field::host, "localhost");
    if (!token.empty()) req.set(http::field::authorization, "Bearer " + token);
    if (!body.is_null()) {
      req.set(http::field::content_type, "application/json");
      req.body() = body.dump();
    }
    req.prepare_payload();
    const Response res = app_->handle(req, RequestContext{"127.0.0.1"});
    return {static_cast<int>(res.result_int()), res.body(), std::string(res[http::field::content_type])};
  }
  Reply get(const std::string& t, const std::string& target) { return call(t, http::verb::get, target); }
  Reply post(const std::string& t, const std::string& target, const json& body = nullptr) {
    return call(t, http::verb::post, target, body);
  }

  // A stored run of `owner` with the example's document (completed), on `rig`.
  std::int64_t run(const std::string& owner, const json& document, const std::string& rig = "sim:cauca-lowcost",
                   const std::string& outcome = "completed") {
    RunStart s;
    s.owner_id = ids.at(owner);
    s.document = document;
    s.preset = "cauca-lowcost";
    s.controller_type = document["controller"]["type"].get<std::string>();
    s.rig = rig;
    s.sample_time_s = 0.001;
    s.samples_planned = 10;
    s.columns = {"t"};
    s.started_at_ms = 1;
    s.software_version = "test";
    const auto id = store_->create_run(s);
    RunFinish f;
    f.outcome = outcome;
    f.ended_at_ms = 2;
    store_->finish_run(id, f);
    return id;
  }

  Store& store() { return *store_; }
  CourseStore& courses() { return store_->courses(); }
  GradingJobs* jobs() { return jobs_.get(); }

 private:
  std::string dir_;
  std::optional<lab_test::EngineDatabase> database_;  // a PostgreSQL database lives as long as the lab
  ServerOptions options_;
  ServerMetrics metrics_;
  std::unique_ptr<Store> store_;
  std::unique_ptr<SessionManager> sessions_;
  std::unique_ptr<App> app_;
  std::unique_ptr<GradingJobs> jobs_;
};

std::string path(std::int64_t id) { return std::to_string(id); }

// An RFC 4180 reader: quoted fields with doubled quotes, CRLF or LF rows.
std::vector<std::vector<std::string>> parse_csv(const std::string& text) {
  std::vector<std::vector<std::string>> rows;
  std::vector<std::string> row;
  std::string field;
  bool quoted = false, in_field = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (quoted) {
      if (c == '"' && i + 1 < text.size() && text[i + 1] == '"') {
        field += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        field += c;
      }
    } else if (c == '"') {
      quoted = true;
      in_field = true;
    } else if (c == ',') {
      row.push_back(field);
      field.clear();
    } else if (c == '\r' || c == '\n') {
      if (c == '\r' && i + 1 < text.size() && text[i + 1] == '\n') ++i;
      row.push_back(field);
      rows.push_back(row);
      row.clear();
      field.clear();
      in_field = false;
    } else {
      field += c;
      in_field = true;
    }
  }
  EXPECT_FALSE(quoted) << "an unterminated quoted field";
  if (in_field || !row.empty()) {
    row.push_back(field);
    rows.push_back(row);
  }
  return rows;
}

const json& criterion(const json& plant, const std::string& metric) {
  for (const auto& c : plant["criteria"])
    if (c["metric"] == metric) return c;
  throw std::runtime_error("no criterion " + metric);
}

// A course of prof with ana and ben enrolled; cai is a student outside it; prof2 another
// instructor; root an admin.
class CourseApi : public ::testing::TestWithParam<lab_test::Engine> {
 protected:
  void SetUp() override {
    lab = std::make_unique<Lab>(GetParam());
    ana = lab->user("ana", Role::student);
    ben = lab->user("ben", Role::student);
    cai = lab->user("cai", Role::student);
    prof = lab->user("prof", Role::instructor);
    prof2 = lab->user("prof2", Role::instructor);
    root = lab->user("root", Role::admin);
    auto c = lab->post(prof, "/api/courses", {{"name", "Control Lab"}});
    ASSERT_EQ(c.status, 201) << c.body;
    course = c.js()["id"];
    EXPECT_EQ(c.js()["join_code"].get<std::string>().size(), 8u);
    auto e = lab->post(prof, "/api/courses/" + path(course) + "/students", {{"usernames", {"ana", " ben ", "nobody", "prof2"}}});
    ASSERT_EQ(e.status, 200) << e.body;
    EXPECT_EQ(e.js()["enrolled"], json({"ana", "ben"}));
    EXPECT_EQ(e.js()["unknown"], json({"nobody"}));
    EXPECT_EQ(e.js()["not_students"], json({"prof2"}));
  }
  // Creates an assignment; returns its id.
  std::int64_t assignment(const json& s, json extra = json::object(), const std::string& title = "Lab 3") {
    extra["title"] = title;
    extra["spec"] = s;
    auto r = lab->post(prof, "/api/courses/" + path(course) + "/assignments", extra);
    EXPECT_EQ(r.status, 201) << r.body;
    return r.js().value("id", std::int64_t{0});
  }
  // Submits; returns the reply (202 expected by callers that check).
  Reply submit(const std::string& token, std::int64_t a, const json& body) {
    return lab->post(token, "/api/assignments/" + path(a) + "/submissions", body);
  }
  json submission(const std::string& token, std::int64_t id) {
    auto r = lab->get(token, "/api/submissions/" + path(id));
    EXPECT_EQ(r.status, 200) << r.body;
    return r.js();
  }
  std::unique_ptr<Lab> lab;
  std::string ana, ben, cai, prof, prof2, root;
  std::int64_t course = 0;
};

}  // namespace

// Issue 7: the paper's Table 4 PD passes the settling criterion that Table 3's fails, graded
// from a stored run (Table 4) and from a controller object (Table 3).
TEST_P(CourseApi, Table4PassesTheCriterionThatTable3FailsThroughTheApi) {
  lab->start_jobs();
  const auto a = assignment(spec());
  const auto run = lab->run("ana", read_example("cauca_pd_table4.json"));
  auto s4 = submit(ana, a, {{"run_id", run}});
  ASSERT_EQ(s4.status, 202) << s4.body;
  EXPECT_EQ(s4.js()["submission"]["attempt"], 1);
  EXPECT_EQ(s4.js()["submission"]["source"], json({{"run_id", run}}));
  EXPECT_EQ(s4.js()["job"]["kind"], "grade");
  auto s3 = submit(ben, a, {{"controller", table(3)}});
  ASSERT_EQ(s3.status, 202) << s3.body;
  lab->wait_jobs();

  const json g4 = submission(prof, s4.js()["submission"]["id"]);
  EXPECT_EQ(g4["status"], "graded");
  EXPECT_EQ(g4["final_points"], 100.0);
  EXPECT_EQ(g4["max_points"], 100.0);
  EXPECT_EQ(g4["rubric_version"], 1);
  EXPECT_EQ(g4["software_version"], MAGLEV_VERSION_FOR_TESTS);
  const auto& settle4 = criterion(g4["grade"]["plants"][0], "settling_time_s");
  EXPECT_TRUE(settle4["passed"].get<bool>());
  EXPECT_LT(settle4["value"].get<double>(), 1.0);

  const json g3 = submission(prof, s3.js()["submission"]["id"]);
  EXPECT_EQ(g3["status"], "graded");
  EXPECT_EQ(g3["final_points"], 0.0);
  EXPECT_EQ(g3["source"], json({{"controller", true}}));
  const auto& settle3 = criterion(g3["grade"]["plants"][0], "settling_time_s");
  EXPECT_FALSE(settle3["passed"].get<bool>());
  EXPECT_NE(settle3["reason"].get<std::string>().find("ball lost"), std::string::npos) << settle3;

  // The students see their own, in the student view.
  const json mine = submission(ana, s4.js()["submission"]["id"]);
  EXPECT_EQ(mine["final_points"], 100.0);
  EXPECT_TRUE(criterion(mine["grade"]["nominal"], "settling_time_s")["passed"].get<bool>());
  EXPECT_FALSE(mine["grade"].contains("plants"));
  const json bens = submission(ben, s3.js()["submission"]["id"]);
  EXPECT_TRUE(bens["grade"]["nominal"]["ball_lost"].get<bool>());

  // The instructor's list: both, latest first; a student's: only their own.
  auto all = lab->get(prof, "/api/assignments/" + path(a) + "/submissions").js()["submissions"];
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[0]["student"], "ben");
  EXPECT_EQ(all[1]["student"], "ana");
  auto own = lab->get(ana, "/api/assignments/" + path(a) + "/submissions").js()["submissions"];
  ASSERT_EQ(own.size(), 1u);
  EXPECT_EQ(own[0]["student"], "ana");
  // and per student across the course
  auto per = lab->get(prof, "/api/courses/" + path(course) + "/students/" + path(lab->ids["ben"]) + "/submissions");
  ASSERT_EQ(per.status, 200) << per.body;
  ASSERT_EQ(per.js()["submissions"].size(), 1u);
  EXPECT_EQ(per.js()["submissions"][0]["final_points"], 0.0);
  auto runs = lab->get(prof, "/api/courses/" + path(course) + "/students/" + path(lab->ids["ana"]) + "/runs");
  ASSERT_EQ(runs.status, 200) << runs.body;
  ASSERT_EQ(runs.js()["runs"].size(), 1u);
  EXPECT_EQ(runs.js()["runs"][0]["id"], run);
}

// Issue 7: a controller that loses the ball on hidden variants loses those points and the grade
// says why; the student sees only the count and a pass summary, never the hidden plants.
TEST_P(CourseApi, LosingTheBallOnAHiddenPlantLosesItsPointsAndSaysWhy) {
  lab->start_jobs();
  const auto a = assignment(spec(hidden_plants()));
  auto s = submit(ana, a, {{"document", read_example("cauca_pd_table4.json")}});
  ASSERT_EQ(s.status, 202) << s.body;
  const auto id = s.js()["submission"]["id"].get<std::int64_t>();
  lab->wait_jobs();

  const json t = submission(prof, id);
  ASSERT_EQ(t["grade"]["plants"].size(), 4u);
  EXPECT_DOUBLE_EQ(t["final_points"].get<double>(), (100.0 + 100.0 + 0 + 0) / 4);
  for (int k : {2, 3}) {
    const json& lost = t["grade"]["plants"][k];
    EXPECT_TRUE(lost["ball_lost"].get<bool>()) << lost["name"];
    EXPECT_EQ(lost["points_earned"], 0.0);
    EXPECT_EQ(lost["reasons"][0].get<std::string>().rfind("ball lost: ", 0), 0u) << lost["reasons"];
    for (const auto& c : lost["criteria"]) EXPECT_EQ(c["reason"].get<std::string>().rfind("ball lost (", 0), 0u) << c;
  }
  EXPECT_EQ(t["grade"]["plants"][2]["name"], "secret-coil-R");

  auto raw = lab->get(ana, "/api/submissions/" + path(id));
  ASSERT_EQ(raw.status, 200);
  const json v = raw.js();
  EXPECT_EQ(v["grade"]["hidden_plants"]["count"], 3);
  EXPECT_EQ(v["grade"]["hidden_plants"]["passed"], 1);
  EXPECT_EQ(v["grade"]["hidden_plants"]["ball_lost"], 2);
  EXPECT_EQ(v["grade"]["hidden_plants"]["summary"], "passed on 1 of 3 hidden plants; ball lost on 2");
  EXPECT_EQ(v["final_points"], 50.0);
  for (const auto& w : kHiddenWords) EXPECT_EQ(raw.body.find(w), std::string::npos) << w << " in " << raw.body;
}

// A regrade after a rubric change changes the points, bumps rubric_version and keeps the old
// grade in the history.
TEST_P(CourseApi, RegradeAfterARubricChangeChangesThePointsAndKeepsHistory) {
  lab->start_jobs();
  const auto a = assignment(spec());
  auto s = submit(ana, a, {{"controller", table(4)}});
  ASSERT_EQ(s.status, 202) << s.body;
  const auto id = s.js()["submission"]["id"].get<std::int64_t>();
  lab->wait_jobs();
  EXPECT_EQ(submission(prof, id)["final_points"], 100.0);

  // The same spec again is no change; a tighter settling bound (Table 4 settles in ~0.74 s) is.
  auto same = lab->call(prof, http::verb::put, "/api/assignments/" + path(a), {{"spec", spec()}});
  ASSERT_EQ(same.status, 200) << same.body;
  EXPECT_EQ(same.js()["rubric_version"], 1);
  auto put = lab->call(prof, http::verb::put, "/api/assignments/" + path(a), {{"spec", spec(json::array(), 0.5)}});
  ASSERT_EQ(put.status, 200) << put.body;
  EXPECT_EQ(put.js()["rubric_version"], 2);
  // not regraded yet: the old grade with its version
  EXPECT_EQ(submission(prof, id)["rubric_version"], 1);

  auto rg = lab->post(prof, "/api/assignments/" + path(a) + "/regrade");
  ASSERT_EQ(rg.status, 202) << rg.body;
  EXPECT_EQ(rg.js()["job"]["kind"], "regrade");
  lab->wait_jobs();
  auto job = lab->get(prof, "/api/jobs/" + path(rg.js()["job"]["id"]));
  EXPECT_EQ(job.js()["status"], "done");

  const json after = submission(prof, id);
  EXPECT_EQ(after["final_points"], 70.0);
  EXPECT_EQ(after["rubric_version"], 2);
  EXPECT_FALSE(criterion(after["grade"]["plants"][0], "settling_time_s")["passed"].get<bool>());
  const auto& history = after["history"]["grades"];
  ASSERT_EQ(history.size(), 2u);
  EXPECT_EQ(history[0]["rubric_version"], 1);
  EXPECT_EQ(history[0]["points"], 100.0);
  EXPECT_EQ(history[1]["rubric_version"], 2);
  EXPECT_EQ(history[1]["points"], 70.0);
  EXPECT_EQ(lab->courses().grade_history(id).size(), 2u);
}

// An override needs a comment and points within the scale; it is recorded with who and when,
// and final_points follows it.
TEST_P(CourseApi, AnOverrideWithACommentIsRecordedAndCounts) {
  lab->start_jobs();
  const auto a = assignment(spec());
  auto s = submit(ben, a, {{"controller", table(3)}});
  ASSERT_EQ(s.status, 202) << s.body;
  const auto id = s.js()["submission"]["id"].get<std::int64_t>();
  lab->wait_jobs();
  EXPECT_EQ(submission(prof, id)["final_points"], 0.0);
  const std::string url = "/api/submissions/" + path(id) + "/override";

  auto no_comment = lab->post(prof, url, {{"points", 40}});
  EXPECT_EQ(no_comment.status, 400);
  EXPECT_NE(no_comment.body.find("body.comment"), std::string::npos) << no_comment.body;
  auto blank = lab->post(prof, url, {{"points", 40}, {"comment", "   "}});
  EXPECT_EQ(blank.status, 400);
  auto too_many = lab->post(prof, url, {{"points", 101}, {"comment", "x"}});
  EXPECT_EQ(too_many.status, 400);
  EXPECT_NE(too_many.body.find("body.points = 101"), std::string::npos) << too_many.body;
  auto negative = lab->post(prof, url, {{"points", -1}, {"comment", "x"}});
  EXPECT_EQ(negative.status, 400);

  const auto before = std::chrono::duration_cast<std::chrono::milliseconds>(
                          std::chrono::system_clock::now().time_since_epoch()).count();
  auto o = lab->post(prof, url, {{"points", 40}, {"comment", "the rig's sensor was miscalibrated"}});
  ASSERT_EQ(o.status, 200) << o.body;
  EXPECT_EQ(o.js()["final_points"], 40.0);
  EXPECT_EQ(o.js()["override"]["by"], "prof");
  EXPECT_EQ(o.js()["override"]["comment"], "the rig's sensor was miscalibrated");
  EXPECT_GE(o.js()["override"]["at_ms"].get<std::int64_t>(), before);
  EXPECT_EQ(o.js()["grade"]["points_earned"], 0.0);   // the grade itself stays

  auto o2 = lab->post(root, url, {{"points", 45}, {"comment", "second look"}});
  ASSERT_EQ(o2.status, 200) << o2.body;
  const json t = submission(prof, id);
  EXPECT_EQ(t["final_points"], 45.0);
  ASSERT_EQ(t["history"]["overrides"].size(), 2u);
  EXPECT_EQ(t["history"]["overrides"][0]["by"], "prof");
  EXPECT_EQ(t["history"]["overrides"][1]["by"], "root");
  EXPECT_EQ(submission(ben, id)["final_points"], 45.0);
}

// Refusals name what was wrong, and a refused submission uses no attempt.
TEST_P(CourseApi, RefusalsNameWhatWasWrong) {
  const auto past = assignment(spec(), {{"deadline_ms", 1000}}, "closed");
  auto late = submit(ana, past, {{"controller", table(4)}});
  EXPECT_EQ(late.status, 400);
  EXPECT_NE(late.body.find("the deadline has passed"), std::string::npos) << late.body;
  EXPECT_NE(late.body.find("1970-01-01T00:00:01Z"), std::string::npos) << late.body;

  const auto once = assignment(spec(), {{"attempt_limit", 1}, {"deadline_ms", std::int64_t{1} << 50}}, "once");
  auto bad_type = submit(ana, once, {{"controller", {{"type", "open-loop"}}}});
  EXPECT_EQ(bad_type.status, 400);
  EXPECT_NE(bad_type.body.find("is not allowed by this assignment"), std::string::npos) << bad_type.body;
  EXPECT_EQ(bad_type.js()["issues"][0]["path"], "controller.type") << bad_type.body;
  auto first = submit(ana, once, {{"controller", table(4)}});
  ASSERT_EQ(first.status, 202) << first.body;
  auto second = submit(ana, once, {{"controller", table(4)}});
  EXPECT_EQ(second.status, 400);
  EXPECT_NE(second.body.find("attempt limit reached: all 1 attempts"), std::string::npos) << second.body;
  EXPECT_EQ(submit(ben, once, {{"controller", table(4)}}).status, 202) << "the limit is per student";
  auto listed = lab->get(ana, "/api/courses/" + path(course) + "/assignments").js()["assignments"];
  ASSERT_EQ(listed.size(), 2u);
  EXPECT_EQ(listed[1]["attempts_used"], 1);

  const auto open = assignment(spec(), {}, "open");
  const auto bens_run = lab->run("ben", read_example("cauca_pd_table4.json"));
  auto not_mine = submit(ana, open, {{"run_id", bens_run}});
  EXPECT_EQ(not_mine.status, 400);
  EXPECT_NE(not_mine.body.find("not one of your runs"), std::string::npos) << not_mine.body;
  auto two = submit(ana, open, {{"controller", table(4)}, {"document", read_example("cauca_pd_table4.json")}});
  EXPECT_EQ(two.status, 400);
  EXPECT_NE(two.body.find("exactly one of run_id, controller or document"), std::string::npos);
  auto other_preset = read_example("ecp_fl.json");
  auto preset = submit(ana, open, {{"document", other_preset}});
  EXPECT_EQ(preset.status, 400);
  EXPECT_NE(preset.body.find("plant.preset"), std::string::npos) << preset.body;

  const auto rig = assignment(spec(), {{"rig_required", true}}, "on the rig");
  auto sim = submit(ana, rig, {{"run_id", lab->run("ana", read_example("cauca_pd_table4.json"))}});
  EXPECT_EQ(sim.status, 400);
  EXPECT_NE(sim.body.find("requires a completed run on a physical rig"), std::string::npos) << sim.body;
  EXPECT_NE(sim.body.find("sim:cauca-lowcost"), std::string::npos) << sim.body;
  auto doc = submit(ana, rig, {{"controller", table(4)}});
  EXPECT_EQ(doc.status, 400);
  EXPECT_NE(doc.body.find("requires a completed run on a physical rig"), std::string::npos) << doc.body;
  auto stopped = submit(ana, rig, {{"run_id", lab->run("ana", read_example("cauca_pd_table4.json"), "lab-rig-1", "stopped")}});
  EXPECT_EQ(stopped.status, 400);
  EXPECT_NE(stopped.body.find("is stopped, not completed"), std::string::npos) << stopped.body;
  auto physical = submit(ana, rig, {{"run_id", lab->run("ana", read_example("cauca_pd_table4.json"), "lab-rig-1")}});
  EXPECT_EQ(physical.status, 202) << physical.body;

  // a bad spec is refused with its issues
  auto bad_spec = lab->post(prof, "/api/courses/" + path(course) + "/assignments",
                            {{"title", "bad"}, {"spec", {{"preset", "cauca-lowcost"}}}});
  EXPECT_EQ(bad_spec.status, 400);
  EXPECT_NE(bad_spec.body.find("body.spec: assignment spec refused"), std::string::npos) << bad_spec.body;
  EXPECT_TRUE(bad_spec.js()["issues"].is_array());
  auto bad_limit = lab->post(prof, "/api/courses/" + path(course) + "/assignments",
                             {{"title", "bad"}, {"spec", spec()}, {"attempt_limit", 0}});
  EXPECT_EQ(bad_limit.status, 400);
  EXPECT_NE(bad_limit.body.find("body.attempt_limit"), std::string::npos) << bad_limit.body;
}

// A job goes queued → running → done, its percent rising to 100 (5 submissions × 6 plants ×
// 10 s, so that it runs long enough to be seen running).
TEST_P(CourseApi, AJobGoesQueuedRunningDoneWithItsPercent) {
  json hidden = json::array();
  for (int k = 1; k <= 5; ++k) hidden.push_back({{"seed", k}, {"variations", {{"mass_kg", 0.05}}}});
  json s = spec(hidden);
  s["duration_s"] = 10;
  const auto a = assignment(s);
  std::vector<std::string> students = {ana, ben};
  for (int i = 0; i < 5; ++i) ASSERT_EQ(submit(students[i % 2], a, {{"controller", table(4)}}).status, 202);
  auto rg = lab->post(prof, "/api/assignments/" + path(a) + "/regrade");
  ASSERT_EQ(rg.status, 202) << rg.body;
  const auto job = rg.js()["job"]["id"].get<std::int64_t>();
  EXPECT_EQ(rg.js()["job"]["status"], "queued");
  EXPECT_EQ(rg.js()["job"]["percent"], 0);
  EXPECT_EQ(rg.js()["job"]["submission_count"], 5);
  // nothing runs without the runner
  EXPECT_EQ(lab->get(prof, "/api/jobs/" + path(job)).js()["status"], "queued");

  lab->start_jobs();
  std::set<std::string> seen;
  std::vector<int> percents;
  json last;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(180);
  while (std::chrono::steady_clock::now() < deadline) {
    last = lab->get(prof, "/api/jobs/" + path(job)).js();
    seen.insert(last["status"].get<std::string>());
    percents.push_back(last["percent"].get<int>());
    if (last["status"] == "done" || last["status"] == "failed") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  EXPECT_EQ(last["status"], "done") << last;
  EXPECT_TRUE(seen.count("running")) << "never seen running";
  EXPECT_EQ(last["percent"], 100);
  EXPECT_EQ(last["done"], 30);
  EXPECT_EQ(last["total"], 30);
  EXPECT_TRUE(last["error"].is_null());
  EXPECT_TRUE(last["finished_at_ms"].is_number());
  EXPECT_TRUE(std::is_sorted(percents.begin(), percents.end())) << "the percent went down";
  EXPECT_TRUE(std::any_of(percents.begin(), percents.end(), [](int p) { return p > 0 && p < 100; }))
      << "no intermediate progress seen";
  // the store has it too (persisted at the end)
  const auto stored = lab->courses().get_job(job);
  EXPECT_EQ(stored->status, "done");
  EXPECT_EQ(stored->done, 30);
}

// The gradebook export: Moodle and Canvas CSV parse back, one row per enrolled student (the
// best final points; empty without a grade), quoted properly.
TEST_P(CourseApi, TheCsvExportForMoodleAndCanvasParsesBack) {
  lab->start_jobs();
  const std::string title = "Lab 3, \"levitate\"";
  const auto a = assignment(spec(), {}, title);
  ASSERT_EQ(submit(ana, a, {{"controller", table(3)}}).status, 202);
  ASSERT_EQ(submit(ana, a, {{"controller", table(4)}}).status, 202);
  auto bens = submit(ben, a, {{"controller", table(3)}});
  ASSERT_EQ(bens.status, 202);
  lab->wait_jobs();
  ASSERT_EQ(lab->post(prof, "/api/submissions/" + path(bens.js()["submission"]["id"]) + "/override",
                      {{"points", 12.5}, {"comment", "partial credit"}}).status, 200);
  // a third student without a submission
  ASSERT_EQ(lab->post(prof, "/api/courses/" + path(course) + "/students", {{"usernames", {"cai"}}}).status, 200);

  auto moodle = lab->get(prof, "/api/assignments/" + path(a) + "/grades.csv?format=moodle");
  ASSERT_EQ(moodle.status, 200) << moodle.body;
  EXPECT_EQ(moodle.content_type, "text/csv; charset=utf-8");
  const auto m = parse_csv(moodle.body);
  ASSERT_EQ(m.size(), 4u) << moodle.body;
  EXPECT_EQ(m[0], (std::vector<std::string>{"Username", title}));
  EXPECT_EQ(m[1], (std::vector<std::string>{"ana", "100"}));
  EXPECT_EQ(m[2], (std::vector<std::string>{"ben", "12.5"}));
  EXPECT_EQ(m[3], (std::vector<std::string>{"cai", ""}));

  auto canvas = lab->get(prof, "/api/assignments/" + path(a) + "/grades.csv?format=canvas");
  ASSERT_EQ(canvas.status, 200) << canvas.body;
  const auto c = parse_csv(canvas.body);
  ASSERT_EQ(c.size(), 5u) << canvas.body;
  EXPECT_EQ(c[0], (std::vector<std::string>{"Student", "ID", "SIS User ID", "SIS Login ID", "Section", title}));
  EXPECT_EQ(c[1], (std::vector<std::string>{"Points Possible", "", "", "", "", "100"}));
  EXPECT_EQ(c[2], (std::vector<std::string>{"ana", "", "", "ana", "Control Lab", "100"}));
  EXPECT_EQ(c[3], (std::vector<std::string>{"ben", "", "", "ben", "Control Lab", "12.5"}));
  EXPECT_EQ(c[4], (std::vector<std::string>{"cai", "", "", "cai", "Control Lab", ""}));
  for (const auto& row : c) EXPECT_EQ(row.size(), 6u);

  EXPECT_EQ(lab->get(prof, "/api/assignments/" + path(a) + "/grades.csv?format=excel").status, 400);
  EXPECT_EQ(lab->get(prof, "/api/assignments/" + path(a) + "/grades.csv").status, 200) << "moodle by default";
}

// A server stopped with a job queued and one running (created in the store, no runner): the
// next start queues the running one again and finishes both, nothing lost.
TEST_P(CourseApi, ARestartWithQueuedAndRunningJobsFinishesThem) {
  const auto a = assignment(spec());
  auto s1 = submit(ana, a, {{"controller", table(4)}});
  ASSERT_EQ(s1.status, 202);
  auto s2 = submit(ben, a, {{"controller", table(3)}});
  ASSERT_EQ(s2.status, 202);
  const auto job1 = s1.js()["job"]["id"].get<std::int64_t>();
  const auto job2 = s2.js()["job"]["id"].get<std::int64_t>();
  // job 1 was being graded when the server was killed
  lab->courses().start_job(job1, 1, 1);
  lab->courses().update_job_progress(job1, 1, 2);
  EXPECT_EQ(lab->courses().get_job(job1)->status, "running");
  EXPECT_EQ(lab->courses().get_job(job2)->status, "queued");

  lab->close();   // the "killed" server
  lab->open();
  EXPECT_EQ(lab->start_jobs(), 1);
  lab->wait_jobs();
  for (auto [job, sub, points] : {std::tuple{job1, s1, 100.0}, std::tuple{job2, s2, 0.0}}) {
    auto j = lab->get(prof, "/api/jobs/" + path(job)).js();
    EXPECT_EQ(j["status"], "done") << j;
    EXPECT_EQ(j["percent"], 100);
    const json t = submission(prof, sub.js()["submission"]["id"]);
    EXPECT_EQ(t["status"], "graded");
    EXPECT_EQ(t["final_points"], points);
    EXPECT_EQ(t["history"]["grades"].size(), 1u);
  }
}

// Courses: join by code (and rotation), rename, remove a student, listings by role.
TEST_P(CourseApi, CoursesJoinCodesAndListings) {
  const auto code = lab->get(prof, "/api/courses/" + path(course)).js()["join_code"].get<std::string>();
  EXPECT_EQ(lab->get(cai, "/api/courses/" + path(course)).status, 404);
  auto wrong = lab->post(cai, "/api/courses/join", {{"join_code", "NOPE2345"}});
  EXPECT_EQ(wrong.status, 404);
  EXPECT_NE(wrong.body.find("no course has the join code"), std::string::npos);
  std::string lower = code;
  for (char& ch : lower) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  auto joined = lab->post(cai, "/api/courses/join", {{"join_code", lower}});
  ASSERT_EQ(joined.status, 200) << joined.body;
  EXPECT_FALSE(joined.js().contains("join_code")) << "students do not see the code";
  EXPECT_EQ(lab->get(cai, "/api/courses/" + path(course)).status, 200);
  EXPECT_EQ(lab->post(prof, "/api/courses/join", {{"join_code", code}}).status, 403);

  auto rotated = lab->post(prof, "/api/courses/" + path(course) + "/join-code");
  ASSERT_EQ(rotated.status, 200);
  EXPECT_NE(rotated.js()["join_code"], code);
  EXPECT_FALSE(lab->courses().find_course_by_join_code(code).has_value());

  auto renamed = lab->call(prof, http::verb::patch, "/api/courses/" + path(course), {{"name", "Control Lab II"}});
  ASSERT_EQ(renamed.status, 200);
  EXPECT_EQ(renamed.js()["name"], "Control Lab II");
  auto detail = lab->get(prof, "/api/courses/" + path(course)).js();
  EXPECT_EQ(detail["student_count"], 3);
  ASSERT_EQ(detail["students"].size(), 3u);
  EXPECT_EQ(detail["students"][2]["username"], "cai");

  auto removed = lab->call(prof, http::verb::delete_,
                           "/api/courses/" + path(course) + "/students/" + path(lab->ids["cai"]));
  ASSERT_EQ(removed.status, 200) << removed.body;
  EXPECT_EQ(lab->get(cai, "/api/courses/" + path(course)).status, 404);
  EXPECT_EQ(lab->call(prof, http::verb::delete_, "/api/courses/" + path(course) + "/students/" + path(lab->ids["cai"])).status, 404);

  auto other = lab->post(prof2, "/api/courses", {{"name", "Other"}});
  ASSERT_EQ(other.status, 201);
  auto mine = lab->get(prof, "/api/courses").js()["courses"];
  ASSERT_EQ(mine.size(), 1u);
  EXPECT_EQ(mine[0]["id"], course);
  EXPECT_EQ(lab->get(root, "/api/courses").js()["courses"].size(), 2u);
  auto anas = lab->get(ana, "/api/courses").js()["courses"];
  ASSERT_EQ(anas.size(), 1u);
  EXPECT_FALSE(anas[0].contains("join_code"));
  EXPECT_EQ(lab->get(cai, "/api/courses").js()["courses"].size(), 0u);
  EXPECT_EQ(lab->get("", "/api/courses").status, 401);
}

// ---- access rules, route by route

namespace {

struct Probe {
  http::verb method;
  std::string target;
  json body;
};

// A course of prof with one graded submission of ana; every teacher route on it.
class CourseAccess : public CourseApi {
 protected:
  void SetUp() override {
    CourseApi::SetUp();
    ASSERT_EQ(lab->post(prof, "/api/courses/" + path(course) + "/students", {{"usernames", {"cai"}}}).status, 200);
    lab->start_jobs();
    a = assignment(spec(hidden_plants()));
    spare = assignment(spec(), {}, "spare");
    run = lab->run("ana", read_example("cauca_pd_table4.json"));
    auto s = submit(ana, a, {{"run_id", run}});
    ASSERT_EQ(s.status, 202) << s.body;
    sub = s.js()["submission"]["id"];
    job = s.js()["job"]["id"];
    lab->wait_jobs();
  }
  // Routes only the course's teacher may use (students: 403).
  std::vector<Probe> teacher_only() const {
    const std::string c = "/api/courses/" + path(course), as = "/api/assignments/" + path(a);
    return {{http::verb::patch, c, {{"name", "renamed"}}},
            {http::verb::post, c + "/join-code", nullptr},
            {http::verb::post, c + "/students", {{"usernames", {"ben"}}}},
            {http::verb::get, c + "/students/" + path(lab->ids.at("ana")) + "/runs", nullptr},
            {http::verb::get, c + "/students/" + path(lab->ids.at("ana")) + "/submissions", nullptr},
            {http::verb::post, c + "/assignments", {{"title", "new"}, {"spec", spec()}}},
            {http::verb::put, as, {{"title", "renamed"}}},
            {http::verb::post, as + "/regrade", nullptr},
            {http::verb::get, as + "/grades.csv?format=moodle", nullptr},
            {http::verb::get, as + "/grades.csv?format=canvas", nullptr},
            {http::verb::post, "/api/submissions/" + path(sub) + "/override", {{"points", 10}, {"comment", "c"}}},
            {http::verb::delete_, c + "/students/" + path(lab->ids.at("cai")), nullptr},
            {http::verb::delete_, "/api/assignments/" + path(spare), nullptr}};
  }
  // Routes a student of the course may read too (their own view).
  std::vector<Probe> shared() const {
    const std::string c = "/api/courses/" + path(course), as = "/api/assignments/" + path(a);
    return {{http::verb::get, c, nullptr},
            {http::verb::get, c + "/assignments", nullptr},
            {http::verb::get, as, nullptr},
            {http::verb::get, as + "/submissions", nullptr},
            {http::verb::get, "/api/submissions/" + path(sub), nullptr},
            {http::verb::get, "/api/jobs/" + path(job), nullptr}};
  }
  std::int64_t a = 0, spare = 0, run = 0, sub = 0, job = 0;
};

std::string name(const Probe& p) { return std::string(http::to_string(p.method)) + " " + p.target; }

}  // namespace

TEST_P(CourseAccess, AStudentGetsForbiddenOnEveryInstructorRoute) {
  auto probes = teacher_only();
  probes.push_back({http::verb::post, "/api/courses", {{"name", "mine"}}});
  for (const auto& p : probes) {
    auto r = lab->call(ana, p.method, p.target, p.body);
    EXPECT_EQ(r.status, 403) << name(p) << ": " << r.body;
    EXPECT_EQ(lab->call(cai, p.method, p.target, p.body).status, 403) << name(p);
  }
  // and nothing changed
  EXPECT_EQ(lab->get(prof, "/api/courses/" + path(course)).js()["name"], "Control Lab");
  EXPECT_EQ(lab->get(prof, "/api/assignments/" + path(spare)).status, 200);
  EXPECT_TRUE(submission(prof, sub)["override"].is_null());
  EXPECT_EQ(lab->get(prof, "/api/courses/" + path(course)).js()["student_count"], 3);
}

TEST_P(CourseAccess, AnotherInstructorGetsNotFoundOnEveryRouteOfTheCourse) {
  auto probes = teacher_only();
  for (const auto& p : shared()) probes.push_back(p);
  probes.push_back({http::verb::post, "/api/assignments/" + path(a) + "/submissions", {{"controller", table(4)}}});
  for (const auto& p : probes) {
    auto r = lab->call(prof2, p.method, p.target, p.body);
    EXPECT_EQ(r.status, 404) << name(p) << ": " << r.body;
  }
  EXPECT_EQ(lab->get(prof2, "/api/courses").js()["courses"].size(), 0u);
  EXPECT_EQ(lab->get(prof, "/api/courses/" + path(course)).js()["name"], "Control Lab");
  EXPECT_EQ(lab->get(prof, "/api/assignments/" + path(spare)).status, 200);
  EXPECT_TRUE(submission(prof, sub)["override"].is_null());
  EXPECT_EQ(lab->get(prof, "/api/courses/" + path(course)).js()["student_count"], 3);
}

// Course staff (an LTI launch makes them; migrations/0004_lti.sql): a teaching assistant of the
// course reads everything its instructor reads and grades, and changes neither the course nor
// its assignments; an instructor of its staff may do all its own instructor may. Both are
// student accounts: the role is the course's, never global.
TEST_P(CourseAccess, ATeachingAssistantReadsAndGradesButChangesNeitherCourseNorSpec) {
  const std::string ta = lab->user("tess", Role::student);
  lab->courses().set_course_staff(course, lab->ids.at("tess"), CourseRole::assistant, 0);
  const std::string c = "/api/courses/" + path(course), as = "/api/assignments/" + path(a);
  for (const auto& p : shared()) EXPECT_EQ(lab->call(ta, p.method, p.target, p.body).status, 200) << name(p);
  EXPECT_TRUE(lab->get(ta, as).js().dump().find("hidden") != std::string::npos) << "the staff view of the spec";
  const std::vector<Probe> grading = {{http::verb::get, c + "/students/" + path(lab->ids.at("ana")) + "/runs", nullptr},
                                      {http::verb::get, c + "/students/" + path(lab->ids.at("ana")) + "/submissions", nullptr},
                                      {http::verb::get, as + "/grades.csv?format=moodle", nullptr},
                                      {http::verb::post, "/api/submissions/" + path(sub) + "/override",
                                       {{"points", 7}, {"comment", "checked by the TA"}}},
                                      {http::verb::post, as + "/regrade", nullptr}};
  for (const auto& p : grading) {
    const auto r = lab->call(ta, p.method, p.target, p.body);
    EXPECT_TRUE(r.status == 200 || r.status == 201 || r.status == 202) << name(p) << ": " << r.status << " " << r.body;
  }
  const std::vector<Probe> changes = {{http::verb::patch, c, {{"name", "renamed"}}},
                                      {http::verb::post, c + "/join-code", nullptr},
                                      {http::verb::post, c + "/students", {{"usernames", {"ben"}}}},
                                      {http::verb::post, c + "/assignments", {{"title", "new"}, {"spec", spec()}}},
                                      {http::verb::put, as, {{"title", "renamed"}}},
                                      {http::verb::delete_, c + "/students/" + path(lab->ids.at("cai")), nullptr},
                                      {http::verb::delete_, "/api/assignments/" + path(spare), nullptr}};
  for (const auto& p : changes) {
    const auto r = lab->call(ta, p.method, p.target, p.body);
    EXPECT_EQ(r.status, 403) << name(p) << ": " << r.body;
    EXPECT_NE(r.body.find("teaching assistants"), std::string::npos) << r.body;
  }
  EXPECT_EQ(lab->get(prof, c).js()["name"], "Control Lab");
  EXPECT_EQ(lab->get(prof, "/api/assignments/" + path(spare)).status, 200);
  EXPECT_EQ(lab->get(ta, "/api/courses").js()["courses"].size(), 1u);
  // Staff of this course only: another course of prof's stays hidden from the TA.
  const auto other = lab->post(prof, "/api/courses", {{"name", "Other"}}).js()["id"];
  EXPECT_EQ(lab->get(ta, "/api/courses/" + path(other)).status, 404);
}

TEST_P(CourseAccess, AnInstructorOfTheCoursesStaffHasItsInstructorsRoutes) {
  const std::string co = lab->user("coteacher", Role::student);
  lab->courses().set_course_staff(course, lab->ids.at("coteacher"), CourseRole::instructor, 0);
  for (const auto& p : teacher_only()) {
    const auto r = lab->call(co, p.method, p.target, p.body);
    EXPECT_TRUE(r.status == 200 || r.status == 201 || r.status == 202) << name(p) << ": " << r.status << " " << r.body;
  }
  // ... but it is not a global instructor: it cannot open a course of its own.
  EXPECT_EQ(lab->post(co, "/api/courses", {{"name", "mine"}}).status, 403);
}

// What staff read is scoped to their courses: the runs of the students enrolled in them (and
// their own), nobody else's, in the list and one by one.
TEST_P(CourseAccess, StaffReadTheRunsOfTheirCoursesStudentsOnly) {
  const std::string r = "/api/runs/" + path(run);
  EXPECT_EQ(lab->get(prof, r).status, 200);
  EXPECT_EQ(lab->get(prof2, r).status, 404) << "an instructor of another course";
  EXPECT_EQ(lab->get(cai, r).status, 404) << "a classmate";
  const auto listed = lab->get(prof, "/api/runs").js();
  EXPECT_EQ(listed["total"], 1) << listed.dump();
  EXPECT_EQ(lab->get(prof2, "/api/runs").js()["total"], 0);
  EXPECT_EQ(lab->get(prof2, "/api/runs?owner=ana").js()["total"], 0);
  EXPECT_EQ(lab->get(root, r).status, 200) << "an admin reads all";
  const std::string ta = lab->user("tina", Role::student);
  EXPECT_EQ(lab->get(ta, r).status, 404);
  lab->courses().set_course_staff(course, lab->ids.at("tina"), CourseRole::assistant, 0);
  EXPECT_EQ(lab->get(ta, r).status, 200) << "a teaching assistant of the course";
  // Once ana leaves the course, its staff no longer read her runs.
  ASSERT_EQ(lab->call(prof, http::verb::delete_, "/api/courses/" + path(course) + "/students/" + path(lab->ids.at("ana"))).status, 200);
  EXPECT_EQ(lab->get(prof, r).status, 404);
}

TEST_P(CourseAccess, AnAdminCanDoEverything) {
  auto probes = shared();
  for (const auto& p : teacher_only()) probes.push_back(p);
  for (const auto& p : probes) {
    auto r = lab->call(root, p.method, p.target, p.body);
    EXPECT_TRUE(r.status == 200 || r.status == 201 || r.status == 202) << name(p) << ": " << r.status << " " << r.body;
  }
  lab->wait_jobs();
  EXPECT_EQ(lab->get(root, "/api/courses/" + path(course)).js()["name"], "renamed");
  EXPECT_EQ(lab->get(root, "/api/assignments/" + path(spare)).status, 404);
  EXPECT_EQ(submission(root, sub)["override"]["by"], "root");
  // the admin sees the instructor's view: the hidden plants
  EXPECT_NE(lab->get(root, "/api/assignments/" + path(a)).body.find("secret-coil-R"), std::string::npos);
  // and the course's own instructor still does everything too
  for (const auto& p : shared()) EXPECT_EQ(lab->call(prof, p.method, p.target, p.body).status, 200) << name(p);
}

TEST_P(CourseAccess, AStudentCannotReadAnotherStudentsSubmissionGradeOrJob) {
  EXPECT_EQ(lab->get(ben, "/api/submissions/" + path(sub)).status, 404);
  EXPECT_EQ(lab->get(ben, "/api/jobs/" + path(job)).status, 404);
  auto list = lab->get(ben, "/api/assignments/" + path(a) + "/submissions");
  ASSERT_EQ(list.status, 200);
  EXPECT_EQ(list.js()["submissions"].size(), 0u);
  EXPECT_EQ(list.body.find("\"ana\""), std::string::npos);
  EXPECT_EQ(lab->get(ben, "/api/courses/" + path(course) + "/students/" + path(lab->ids["ana"]) + "/submissions").status, 403);
  EXPECT_EQ(lab->post(ben, "/api/submissions/" + path(sub) + "/override", {{"points", 100}, {"comment", "mine now"}}).status, 403);
  EXPECT_EQ(lab->get(ben, "/api/courses/" + path(course)).js().contains("students"), false);
  // a student outside the course sees nothing of it
  const std::string eve = lab->user("eve", Role::student);
  for (const auto& p : shared()) EXPECT_EQ(lab->call(eve, p.method, p.target, p.body).status, 404) << name(p);
  EXPECT_EQ(submit(eve, a, {{"controller", table(4)}}).status, 404);
  // and an anonymous caller nothing at all
  for (const auto& p : shared()) EXPECT_EQ(lab->call("", p.method, p.target, p.body).status, 401) << name(p);
}

// The hidden variants never appear in a student's response, raw body text.
TEST_P(CourseAccess, TheHiddenPlantsNeverReachAStudent) {
  std::vector<Reply> replies;
  for (const auto& p : shared()) replies.push_back(lab->call(ana, p.method, p.target, p.body));
  replies.push_back(lab->get(ana, "/api/courses"));
  replies.push_back(submit(ana, a, {{"controller", table(4)}}));
  lab->wait_jobs();
  replies.push_back(lab->get(ana, "/api/assignments/" + path(a) + "/submissions"));
  for (const auto& r : replies) {
    EXPECT_LT(r.status, 300) << r.body;
    for (const auto& w : kHiddenWords) EXPECT_EQ(r.body.find(w), std::string::npos) << w << " in " << r.body;
  }
  const json as = lab->get(ana, "/api/assignments/" + path(a)).js();
  EXPECT_FALSE(as.contains("spec"));
  EXPECT_EQ(as["student_spec"]["hidden_plant_count"], 3);
  EXPECT_EQ(as["student_spec"]["rubric"].size(), 3u);
  // while the instructor's view has them
  const auto t = lab->get(prof, "/api/submissions/" + path(sub));
  for (const auto& w : {"secret-coil-L", "resistance_Ohm", "varied"}) EXPECT_NE(t.body.find(w), std::string::npos) << w;
}

// The course API on both engines: SQLite and PostgreSQL (a fresh database on the test cluster).
INSTANTIATE_TEST_SUITE_P(Engines, CourseApi, ::testing::Values(lab_test::Engine::sqlite, lab_test::Engine::postgresql),
                         lab_test::engine_name);
INSTANTIATE_TEST_SUITE_P(Engines, CourseAccess, ::testing::Values(lab_test::Engine::sqlite, lab_test::Engine::postgresql),
                         lab_test::engine_name);
