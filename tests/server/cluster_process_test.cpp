// Several lab servers behind nginx, on one machine (docs/scale-out.md): a fresh PostgreSQL
// database on the test cluster, two `maglev-lab serve` processes on it with short leases, and
// Debian's nginx with deploy/nginx.conf in front. A browser-less client runs sessions through
// nginx and watches streams that reach the other server; a server SIGKILLed mid-run has its
// sessions end aborted after its lease (its viewers told so by the server they reached) while
// the other's finish untouched; and a grading job a dead server was running is finished by the
// survivor. Loopback only; every wait is bounded.
#include "postgresql.h"
#include "nginx_process.h"
#include "server_process.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <thread>

namespace {

namespace fs = std::filesystem;
using lab_test::HttpClient;
using lab_test::json;
using lab_test::ServerProcess;
using lab_test::Viewer;
using lab_test::Nginx;
using lab_test::temp_dir;

constexpr double kLeaseS = 1.5;

// Two servers on one PostgreSQL database and nginx in front; the demo accounts' passwords.
class Cluster : public ::testing::Test {
 protected:
  void SetUp() override {
    web_ = temp_dir("web");
    a_ = start("a");
    ASSERT_GT(a_->port, 0) << "server a did not start";
    for (const auto& line : a_->lines) {
      std::smatch m;
      static const std::regex demo("demo (student|instructor): user '([^']+)', password '([^']+)'");
      if (std::regex_search(line, m, demo)) accounts_[m[1]] = {m[2], m[3]};
    }
    ASSERT_EQ(accounts_.size(), 2u) << "no demo accounts";
    b_ = start("b");
    ASSERT_GT(b_->port, 0) << "server b did not start";
    nginx_ = std::make_unique<Nginx>(std::vector<unsigned short>{a_->port, b_->port});
  }
  void TearDown() override {
    nginx_.reset();
    a_.reset();
    b_.reset();
    std::error_code ec;
    fs::remove_all(web_, ec);
  }
  std::unique_ptr<ServerProcess> start(const std::string& id) {
    return std::make_unique<ServerProcess>(
        db_.url(), web_, 30.0,
        std::vector<std::string>{"--server-id", id, "--lease-s", std::to_string(kLeaseS), "--trusted-proxies",
                                 "127.0.0.1", "--max-sessions-per-user", "20"});
  }
  HttpClient signed_in(unsigned short port, const std::string& role) {
    HttpClient c(port);
    const auto r = c.login(accounts_.at(role).first, accounts_.at(role).second);
    EXPECT_EQ(r.status, 200) << r.body;
    return c;
  }
  // Which server holds a live session: asked directly, as another server would (X-Maglev-Hop).
  std::string holder(HttpClient& c, const std::string& session) {
    for (auto [name, port] : {std::pair{"a", a_->port}, std::pair{"b", b_->port}}) {
      HttpClient direct(port);
      direct.cookie = c.cookie;
      if (direct.request(boost::beast::http::verb::get, "/api/sessions/" + session, "", {{"X-Maglev-Hop", "1"}}).status == 200)
        return name;
    }
    return "";
  }
  // The stored run, once its outcome is `outcome` (or after 10 s, as it is then).
  static json stored_run(HttpClient& c, std::int64_t run, const std::string& outcome) {
    json j;
    for (int i = 0; i < 100; ++i) {
      const auto r = c.get("/api/runs/" + std::to_string(run));
      j = r.js();
      if (r.status == 200 && j.value("outcome", "") == outcome) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return j;
  }
  static json experiment(double duration_s) { return lab_test::example_document("cauca_pd_table4.json", duration_s); }

  lab_test::PostgresDatabase db_;
  std::string web_;
  std::map<std::string, std::pair<std::string, std::string>> accounts_;
  std::unique_ptr<ServerProcess> a_, b_;
  std::unique_ptr<Nginx> nginx_;
};

TEST_F(Cluster, SessionsThroughNginxLandOnBothServersAndEveryStreamGetsEverySample) {
  HttpClient c = signed_in(nginx_->port, "student");
  constexpr double kDuration = 1.0;
  std::vector<std::string> ids;
  std::set<std::string> holders;
  for (int i = 0; i < 4; ++i) {
    const auto r = c.post("/api/sessions", json{{"experiment", experiment(kDuration)}});
    ASSERT_EQ(r.status, 201) << r.body;
    ids.push_back(r.js()["id"]);
    holders.insert(holder(c, ids.back()));
  }
  EXPECT_EQ(holders, (std::set<std::string>{"a", "b"})) << "nginx spread the sessions over both servers";
  // Every session watched from both servers (one of the two streams proxied) and through nginx.
  std::vector<std::unique_ptr<Viewer>> viewers;
  for (const auto& id : ids)
    for (auto port : {a_->port, b_->port, nginx_->port}) {
      viewers.push_back(std::make_unique<Viewer>(port, id, c.cookie));
      ASSERT_FALSE(viewers.back()->handshake_error()) << viewers.back()->handshake_error().message() << " on " << port;
    }
  for (const auto& id : ids) {   // started through nginx: some of these are proxied too
    const auto r = c.post("/api/sessions/" + id + "/start");
    ASSERT_EQ(r.status, 200) << r.body;
  }
  const auto rows = static_cast<std::size_t>(kDuration / 0.001);
  std::vector<std::thread> readers;
  for (auto& v : viewers) readers.emplace_back([&v] { v->read_all(30.0); });
  for (auto& t : readers) t.join();
  for (std::size_t i = 0; i < viewers.size(); ++i) {
    const Viewer& v = *viewers[i];
    ASSERT_GT(v.columns, 0u) << "viewer " << i;
    EXPECT_EQ(v.values.size() / v.columns, rows) << "viewer " << i << " of session " << ids[i / 3];
    ASSERT_FALSE(v.events.empty());
    EXPECT_EQ(v.events.back()["event"], "stopped");
    EXPECT_EQ(v.events.back()["outcome"], "completed") << v.events.back();
  }
  // The runs are stored and read the same from either server.
  for (const auto& id : ids) {
    const auto s = c.get("/api/sessions/" + id);
    ASSERT_EQ(s.status, 200) << s.body;
    const auto run = s.js()["run_id"].get<std::int64_t>();
    for (auto port : {a_->port, b_->port}) {
      HttpClient direct(port);
      direct.cookie = c.cookie;
      // The end is written by the holder's storage writer within a second of the session's end.
      const json r = stored_run(direct, run, "completed");
      EXPECT_EQ(r["outcome"], "completed") << r;
      EXPECT_EQ(r["samples_done"], static_cast<int>(rows));
    }
  }
}

TEST_F(Cluster, AServerKilledMidRunHasItsSessionsAbortedAfterItsLeaseAndTheOthersFinish) {
  HttpClient c = signed_in(nginx_->port, "student");
  HttpClient on_a(a_->port), on_b(b_->port);
  on_a.cookie = on_b.cookie = c.cookie;
  const auto doomed = on_a.post("/api/sessions", json{{"experiment", experiment(30.0)}});
  ASSERT_EQ(doomed.status, 201) << doomed.body;
  const auto fine = on_b.post("/api/sessions", json{{"experiment", experiment(3.0)}});
  ASSERT_EQ(fine.status, 201) << fine.body;
  const std::string doomed_id = doomed.js()["id"], fine_id = fine.js()["id"];
  const auto doomed_run = doomed.js()["run_id"].get<std::int64_t>();
  Viewer through_b(b_->port, doomed_id, c.cookie);   // proxied to a
  ASSERT_FALSE(through_b.handshake_error());
  // Straight to b: through nginx it could be relayed by a, and a relay dies with its server.
  Viewer fine_viewer(b_->port, fine_id, c.cookie);
  ASSERT_FALSE(fine_viewer.handshake_error());
  ASSERT_EQ(c.post("/api/sessions/" + doomed_id + "/start").status, 200);
  ASSERT_EQ(c.post("/api/sessions/" + fine_id + "/start").status, 200);
  std::thread watch_doomed([&] { through_b.read_all(30.0); });
  std::thread watch_fine([&] { fine_viewer.read_all(30.0); });
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  const auto killed_at = std::chrono::steady_clock::now();
  a_->kill_hard();
  watch_doomed.join();
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - killed_at).count();
  watch_fine.join();

  // The viewer on b was told by b: stopped, aborted, naming the dead server, after the lease.
  ASSERT_FALSE(through_b.events.empty()) << "no event after the kill";
  const json last = through_b.events.back();
  EXPECT_EQ(last["event"], "stopped") << last;
  EXPECT_EQ(last["outcome"], "aborted") << last;
  EXPECT_NE(last["reason"].get<std::string>().find("server a"), std::string::npos) << last;
  EXPECT_GE(waited, kLeaseS - 0.9) << "ended before the lease could run out";
  EXPECT_LT(waited, 3 * kLeaseS + 10.0);
  EXPECT_GT(through_b.values.size(), 0u) << "samples flowed through b before the kill";
  // b's own session finished untouched.
  ASSERT_FALSE(fine_viewer.events.empty());
  EXPECT_EQ(fine_viewer.events.back()["outcome"], "completed") << fine_viewer.events.back();
  EXPECT_EQ(fine_viewer.values.size() / std::max<std::uint32_t>(fine_viewer.columns, 1), 3000u);
  // Stored: the dead server's run aborted with the samples it stored; readable through nginx.
  EXPECT_EQ(stored_run(c, doomed_run, "aborted")["outcome"], "aborted");
  // A viewer that comes back now (through nginx: only b answers) learns how the session ended.
  Viewer late(nginx_->port, doomed_id, c.cookie);
  ASSERT_FALSE(late.handshake_error()) << late.handshake_status();
  late.read_all(10.0);
  ASSERT_EQ(late.events.size(), 1u);
  EXPECT_EQ(late.events[0]["outcome"], "aborted");
  // Requests for the dead server's session through nginx: answered, not hung.
  EXPECT_EQ(c.get("/api/sessions/" + doomed_id).status, 404);
}

TEST_F(Cluster, AGradingJobADeadServerWasRunningIsFinishedByTheSurvivor) {
  b_.reset();   // only a takes the job
  HttpClient prof = signed_in(a_->port, "instructor");
  HttpClient ana = signed_in(a_->port, "student");
  const auto course = prof.post("/api/courses", json{{"name", "Control Lab"}});
  ASSERT_EQ(course.status, 201) << course.body;
  const auto join = ana.post("/api/courses/join", json{{"join_code", course.js()["join_code"]}});
  ASSERT_EQ(join.status, 200) << join.body;
  // Enough hidden plants that grading takes a while.
  json hidden = json::array();
  for (int i = 0; i < 40; ++i) hidden.push_back({{"name", "p" + std::to_string(i)}, {"seed", i + 1}, {"variations", {{"inductance_L1_H", 0.2}}}});
  const json spec = {{"name", "levitate"}, {"preset", "cauca-lowcost"}, {"plant", {{"initial_state", {{"gap_m", 0.008}}}}},
                     {"reference", {{"type", "constant"}, {"value_m", 0.005}}}, {"duration_s", 10},
                     {"allowed_controller_types", {"pd", "pid"}},
                     {"rubric", json::array({{{"metric", "settling_time_s"}, {"comparison", "at_most"}, {"bound", 1.0}, {"points", 100}}})},
                     {"hidden_plants", hidden}};
  const auto a = prof.post("/api/courses/" + std::to_string(course.js()["id"].get<std::int64_t>()) + "/assignments",
                           json{{"title", "Lab"}, {"spec", spec}});
  ASSERT_EQ(a.status, 201) << a.body;
  std::ifstream in(std::string(MAGLEV_SOURCE_DIR) + "/examples/cauca_pd_table4.json");
  const json controller = json::parse(in)["controller"];
  const auto sub = ana.post("/api/assignments/" + std::to_string(a.js()["id"].get<std::int64_t>()) + "/submissions",
                            json{{"controller", controller}});
  ASSERT_EQ(sub.status, 202) << sub.body;
  const std::string job = "/api/jobs/" + std::to_string(sub.js()["job"]["id"].get<std::int64_t>());
  // Killed while it grades.
  std::string status;
  for (int i = 0; i < 400 && status != "running"; ++i) {
    status = prof.get(job).js().value("status", "");
    if (status != "running") std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(status, "running") << "the job was not seen running on a";
  a_->kill_hard();
  b_ = start("b");
  ASSERT_GT(b_->port, 0);
  HttpClient prof_b(b_->port);
  prof_b.cookie = prof.cookie;
  json j;
  for (int i = 0; i < 600; ++i) {
    j = prof_b.get(job).js();
    if (j.value("status", "") == "done") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_EQ(j["status"], "done") << j;
  const auto s = prof_b.get("/api/submissions/" + std::to_string(sub.js()["submission"]["id"].get<std::int64_t>())).js();
  EXPECT_EQ(s["status"], "graded") << s;
  EXPECT_EQ(s["history"]["grades"].size(), 1u) << "graded once, by the survivor";
}

}  // namespace
