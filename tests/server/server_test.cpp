// The lab server over loopback, driven by real HTTP and WebSocket clients: sign in, run a 3 s
// experiment of each preset while a viewer watches, change the setpoint mid-run, fetch the
// stored run, its CSV and a bit-for-bit replay; bad input; access rules; the OpenAPI document.
#include "lab_client.h"

#include "maglev/server/api.h"

#include <gtest/gtest.h>

#include <fstream>
#include <set>
#include <sstream>

using namespace lab_test;
using maglev::server::Role;

namespace {

json read_example(const std::string& name) {
  std::ifstream in(std::string(MAGLEV_SOURCE_DIR) + "/examples/" + name);
  return json::parse(in);
}

// The papers' experiments, cut to 3 s.
json three_seconds(const std::string& example) {
  json doc = read_example(example);
  doc["duration_s"] = 3.0;
  return doc;
}

class ServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    server = std::make_unique<RunningServer>();
    server->add_user("ana", Role::student, "ana-password");
    server->add_user("ben", Role::student, "ben-password");
    server->add_user("prof", Role::instructor, "prof-password");
    server->add_user("root", Role::admin, "root-password");
  }
  HttpClient client(const std::string& user = "", const std::string& password = "") {
    HttpClient c(server->port());
    if (!user.empty()) {
      EXPECT_EQ(c.login(user, password).status, 200);
    }
    return c;
  }
  std::unique_ptr<RunningServer> server;
};

}  // namespace

TEST_F(ServerTest, SignInOutAndMe) {
  HttpClient c(server->port());
  EXPECT_EQ(c.get("/api/me").status, 401);
  auto bad = c.login("ana", "wrong-password");
  EXPECT_EQ(bad.status, 401);
  EXPECT_NE(bad.body.find("user name or password is wrong"), std::string::npos);
  auto ok = c.login("ana", "ana-password");
  ASSERT_EQ(ok.status, 200);
  const auto cookie_header = ok.headers["Set-Cookie"];
  EXPECT_NE(cookie_header.find("HttpOnly"), std::string::npos);
  EXPECT_NE(cookie_header.find("SameSite=Strict"), std::string::npos);
  EXPECT_EQ(c.get("/api/me").js()["username"], "ana");
  EXPECT_EQ(c.post("/api/logout").status, 200);
  EXPECT_EQ(c.get("/api/me").status, 401);   // the token was revoked, not just forgotten

  // Bearer tokens for scripts
  HttpClient script(server->port());
  auto t = script.post("/api/tokens", json{{"username", "prof"}, {"password", "prof-password"}});
  ASSERT_EQ(t.status, 201);
  script.bearer = t.js()["token"];
  EXPECT_EQ(script.get("/api/me").js()["role"], "instructor");
  script.bearer = "not-a-token";
  EXPECT_EQ(script.get("/api/me").status, 401);
}

TEST_F(ServerTest, EachPresetRunsLiveStreamsEverySampleAndIsStored) {
  struct Case {
    std::string example;
    double new_setpoint_m;
  };
  const std::vector<Case> cases = {{"cauca_pd_table4.json", 0.006},
                                   {"ecp_fl.json", 0.015},
                                   {"quanser_cori_steps.json", 0.0095}};
  HttpClient c = client("ana", "ana-password");
  std::vector<std::string> ids;
  std::vector<std::unique_ptr<Viewer>> viewers;
  for (const auto& k : cases) {
    auto r = c.post("/api/sessions", three_seconds(k.example));
    ASSERT_EQ(r.status, 201) << r.body;
    ids.push_back(r.js()["id"]);
    EXPECT_EQ(r.js()["state"], "created");
    viewers.push_back(std::make_unique<Viewer>(server->port(), ids.back(), c.cookie));
    ASSERT_FALSE(viewers.back()->handshake_error()) << viewers.back()->handshake_error().message();
  }
  std::vector<std::thread> readers;
  for (auto& v : viewers) readers.emplace_back([&v] { v->read_all(20.0); });
  for (const auto& id : ids) ASSERT_EQ(c.post("/api/sessions/" + id + "/start").status, 200);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  std::vector<long> change_samples;
  for (size_t i = 0; i < cases.size(); ++i) {
    auto r = c.post("/api/sessions/" + ids[i] + "/changes",
                    json{{"reference", {{"type", "constant"}, {"value_m", cases[i].new_setpoint_m}}}});
    ASSERT_EQ(r.status, 200) << r.body;
    change_samples.push_back(r.js()["sample"]);
    EXPECT_GT(change_samples.back(), 1000);
    EXPECT_LT(change_samples.back(), 2900);
  }
  for (auto& t : readers) t.join();

  for (size_t i = 0; i < cases.size(); ++i) {
    SCOPED_TRACE(cases[i].example);
    const Viewer& v = *viewers[i];
    // every sample exactly once, in order
    // the viewer registered before its upgrade was answered, and before the session started
    ASSERT_EQ(v.hello["next_sample"], 0) << v.hello.dump();
    std::uint64_t next = v.hello["next_sample"];
    for (auto [first, rows] : v.frames) {
      EXPECT_EQ(first, next);
      next = first + rows;
    }
    EXPECT_EQ(next, 3000u);
    EXPECT_EQ(v.dropped_reported, 0u);
    ASSERT_EQ(v.hello["columns"].size(), v.columns);
    bool saw_change = false, saw_stop = false;
    for (const auto& e : v.events) {
      if (e["event"] == "changed") saw_change = e["sample"] == change_samples[i];
      if (e["event"] == "stopped") saw_stop = e["outcome"] == "completed";
    }
    EXPECT_TRUE(saw_change);
    EXPECT_TRUE(saw_stop);

    // the stored run
    auto st = c.get("/api/sessions/" + ids[i]).js();
    EXPECT_EQ(st["state"], "completed");
    const auto run_id = st["run_id"].get<long>();
    // the writer thread finishes the run shortly after the session ends
    json run;
    for (int tries = 0; tries < 100; ++tries) {
      run = c.get("/api/runs/" + std::to_string(run_id)).js();
      if (run["outcome"] != "running") break;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    EXPECT_EQ(run["outcome"], "completed");
    EXPECT_EQ(run["samples_done"], 3000);
    EXPECT_EQ(run["owner"], "ana");
    EXPECT_EQ(run["software_version"], MAGLEV_VERSION_FOR_TESTS);
    ASSERT_EQ(run["changes"].size(), 1u);
    EXPECT_EQ(run["changes"][0]["sample"], change_samples[i]);
    EXPECT_TRUE(run["metrics"].is_object());
    EXPECT_TRUE(run["metrics"]["iae"].is_number());

    // the CSV: header + 3000 rows; the reference column switches at the change sample
    auto csv = c.get("/api/runs/" + std::to_string(run_id) + "/trace.csv");
    ASSERT_EQ(csv.status, 200);
    std::istringstream in(csv.body);
    std::string line;
    std::getline(in, line);
    EXPECT_EQ(line.rfind("t_s,reference_m,gap_m", 0), 0u) << line;
    long rows = 0;
    std::vector<double> reference;
    while (std::getline(in, line)) {
      ++rows;
      const auto c1 = line.find(','), c2 = line.find(',', c1 + 1);
      reference.push_back(std::stod(line.substr(c1 + 1, c2 - c1 - 1)));
    }
    EXPECT_EQ(rows, 3000);
    const auto k = static_cast<size_t>(change_samples[i]);
    EXPECT_NE(reference[k - 1], cases[i].new_setpoint_m);
    EXPECT_EQ(reference[k], cases[i].new_setpoint_m);
    EXPECT_EQ(reference.back(), cases[i].new_setpoint_m);

    // what the viewer received is the stored trace, bit for bit
    auto tj = c.get("/api/runs/" + std::to_string(run_id) + "/trace.json").js();
    ASSERT_EQ(tj["rows"], 3000);
    const auto& gap = tj["data"]["gap_m"];
    size_t gap_col = 0;
    for (size_t col = 0; col < v.columns; ++col)
      if (v.hello["columns"][col] == "gap_m") gap_col = col;
    for (size_t r = 0; r < 3000; r += 250) EXPECT_EQ(gap[r].get<double>(), v.values[r * v.columns + gap_col]);

    // the replay reproduces it bit for bit, the live change included
    auto rep = c.post("/api/runs/" + std::to_string(run_id) + "/replay");
    ASSERT_EQ(rep.status, 200) << rep.body;
    EXPECT_TRUE(rep.js()["matches"].get<bool>()) << rep.body;
  }
  // history
  auto list = c.get("/api/runs?sort=started_at&order=asc");
  ASSERT_EQ(list.status, 200);
  EXPECT_EQ(list.js()["total"], 3);
}

// The stopped event is sent once the run's end is stored: a page that fetches the run as soon as
// its stream says `stopped` finds the outcome and the metrics (before, 3 of 8 such fetches still
// said "running", without metrics). Completed and stopped runs, eight of them.
TEST_F(ServerTest, TheStoppedEventComesAfterTheRunsEndIsStored) {
  HttpClient c = client("ana", "ana-password");
  for (int i = 0; i < 8; ++i) {
    json doc = three_seconds("cauca_pd_table4.json");
    doc["duration_s"] = i % 2 == 0 ? 0.3 : 30.0;
    const auto created = c.post("/api/sessions", json{{"experiment", doc}});
    ASSERT_EQ(created.status, 201) << created.body;
    const std::string id = created.js()["id"];
    Viewer v(server->port(), id, c.cookie);
    ASSERT_FALSE(v.handshake_error());
    ASSERT_EQ(c.post("/api/sessions/" + id + "/start").status, 200);
    std::thread reader([&] { v.read_all(30.0); });
    if (i % 2 == 1) {
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
      ASSERT_EQ(c.post("/api/sessions/" + id + "/stop").status, 200);
    }
    reader.join();
    ASSERT_FALSE(v.events.empty());
    const json last = v.events.back();
    ASSERT_EQ(last["event"], "stopped") << last;
    const auto run = c.get("/api/runs/" + std::to_string(created.js()["run_id"].get<std::int64_t>()));
    ASSERT_EQ(run.status, 200);
    EXPECT_EQ(run.js()["outcome"], last["outcome"]) << i << ": " << run.body.substr(0, 300);
    EXPECT_TRUE(run.js()["metrics"].is_object()) << i;
  }
}

TEST_F(ServerTest, PauseResumeStopAndControllerChange) {
  HttpClient c = client("ana", "ana-password");
  json doc = three_seconds("cauca_pd_table4.json");
  doc["duration_s"] = 20.0;
  auto r = c.post("/api/sessions", json{{"experiment", doc}, {"start", true}});
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string id = r.js()["id"];
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  auto p = c.post("/api/sessions/" + id + "/pause");
  ASSERT_EQ(p.status, 200);
  const long at_pause = p.js()["samples_done"];
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(c.get("/api/sessions/" + id).js()["samples_done"], at_pause);   // paused means paused
  EXPECT_EQ(c.post("/api/sessions/" + id + "/pause").status, 409);
  ASSERT_EQ(c.post("/api/sessions/" + id + "/resume").status, 200);
  const double kp = c.get("/api/sessions/" + id).js()["controller"]["parameters"]["Kp"];
  auto ch = c.post("/api/sessions/" + id + "/changes", json{{"controller", {{"parameters", {{"Kp", 1.1 * kp}}}}}});
  EXPECT_EQ(ch.status, 200) << ch.body;
  EXPECT_EQ(ch.js()["controller"]["parameters"]["Kp"], 1.1 * kp);
  auto bad = c.post("/api/sessions/" + id + "/changes", json{{"controller", {{"type", "lqr"}}}});
  EXPECT_EQ(bad.status, 400);
  EXPECT_NE(bad.body.find("controller.type"), std::string::npos) << bad.body;
  auto bad_ref = c.post("/api/sessions/" + id + "/changes", json{{"reference", {{"value_m", "high"}}}});
  EXPECT_EQ(bad_ref.status, 400);
  EXPECT_NE(bad_ref.body.find("reference.value_m"), std::string::npos) << bad_ref.body;
  // A setpoint outside the travel is refused (and not recorded: the run keeps one change).
  auto far = c.post("/api/sessions/" + id + "/changes", json{{"reference", {{"value_m", -1.0}}}});
  EXPECT_EQ(far.status, 400);
  EXPECT_NE(far.body.find("outside the travel"), std::string::npos) << far.body;
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  auto s = c.post("/api/sessions/" + id + "/stop");
  ASSERT_EQ(s.status, 200);
  EXPECT_EQ(s.js()["state"], "stopped");
  EXPECT_EQ(c.post("/api/sessions/" + id + "/stop").status, 409);
  server->server().app().sessions().drain_store();
  auto run = c.get("/api/runs/" + std::to_string(s.js()["run_id"].get<long>())).js();
  EXPECT_EQ(run["outcome"], "stopped");
  EXPECT_EQ(run["reason"], "stopped by user");
  EXPECT_EQ(run["changes"].size(), 1u);
  EXPECT_EQ(run["samples_done"], s.js()["samples_done"]);
  auto rep = c.post("/api/runs/" + std::to_string(s.js()["run_id"].get<long>()) + "/replay");
  EXPECT_TRUE(rep.js()["matches"].get<bool>()) << rep.body;
}

TEST_F(ServerTest, BadInputGetsTheRightStatusAndTheServerKeepsServing) {
  HttpClient c = client("ana", "ana-password");
  auto expect = [&](const Reply& r, int status, const std::string& text) {
    EXPECT_EQ(r.status, status) << r.body;
    EXPECT_NE(r.body.find(text), std::string::npos) << r.body;
    if (status >= 400) {
      EXPECT_TRUE(r.js().contains("error")) << r.body;
    }
  };
  expect(c.post("/api/sessions", std::string("{\"plant\": ")), 400, "not valid JSON");
  expect(c.post("/api/sessions", std::string("{\"duration_s\": NaN}")), 400, "not valid JSON");
  expect(c.post("/api/login", json{{"username", 5}, {"password", "x"}}), 400, "body.username: must be a string");
  expect(c.post("/api/login", json{{"username", "ana"}, {"password", "x"}, {"remember", true}}), 400,
         "body.remember: unknown field");
  json doc = three_seconds("cauca_pd_table4.json");
  doc["sample_time_s"] = 1.0;
  doc["plant"]["parameters"] = {{"mass_kg", -1.0}};
  doc["colour"] = "red";
  auto invalid = c.post("/api/sessions", doc);
  expect(invalid, 400, "sample_time_s");
  std::set<std::string> paths;
  const json invalid_body = invalid.js();
  for (auto& i : invalid_body["issues"]) paths.insert(i["path"]);
  EXPECT_EQ(paths.size(), 3u) << invalid.body;
  EXPECT_TRUE(paths.count("sample_time_s"));
  EXPECT_TRUE(paths.count("plant.parameters.mass_kg"));
  EXPECT_TRUE(paths.count("colour"));
  doc = three_seconds("cauca_pd_table4.json");
  doc["duration_s"] = 100000.0;
  expect(c.post("/api/sessions", doc), 400, "duration_s");
  // oversized body
  std::string big(2 * 1024 * 1024, ' ');
  big = "{\"x\": \"" + big + "\"}";
  expect(c.post("/api/sessions", big), 413, "larger than");
  // path traversal on static files
  for (const char* t : {"/../../etc/passwd", "/%2e%2e/%2e%2e/etc/passwd", "/a/..%2f..%2fetc/passwd", "/..\\..\\etc\\passwd"}) {
    auto r = c.get(t);
    EXPECT_TRUE(r.status == 400 || r.status == 404) << t << " " << r.status;
    EXPECT_EQ(r.body.find("root:"), std::string::npos) << t;
  }
  expect(c.get("/%zz"), 400, "malformed percent escape");
  // SQL metacharacters in every string field
  const std::string evil = "x'; DROP TABLE runs; --";
  expect(c.post("/api/login", json{{"username", evil}, {"password", evil}}), 401, "wrong");
  doc = three_seconds("cauca_pd_table4.json");
  doc["name"] = evil;
  doc["description"] = "\" OR 1=1 --";
  auto ok = c.post("/api/sessions", json{{"experiment", doc}, {"start", false}});
  ASSERT_EQ(ok.status, 201) << ok.body;
  doc["plant"]["preset"] = evil;
  expect(c.post("/api/sessions", doc), 400, "plant.preset");
  expect(c.get("/api/runs?preset=" + std::string("x%27%3B%20DROP%20TABLE%20runs%3B%20--")), 200, "runs");
  expect(c.get("/api/runs?sort=started_at%3B%20DROP%20TABLE%20runs"), 400, "sort");
  expect(c.get("/api/runs?limit=0"), 400, "query limit = '0'");
  expect(c.get("/api/runs?color=red"), 400, "query color: unknown parameter");
  expect(c.get("/api/runs/1%27%20OR%201=1"), 404, "run not found");
  // the stored run still has its name, literally
  const long run_id = ok.js()["run_id"];
  EXPECT_EQ(c.get("/api/runs/" + std::to_string(run_id)).js()["document"]["name"], evil);
  // another user's run and session: 404, not 403, so their existence does not leak
  HttpClient ben = client("ben", "ben-password");
  expect(ben.get("/api/runs/" + std::to_string(run_id)), 404, "run not found");
  expect(ben.del("/api/runs/" + std::to_string(run_id)), 404, "run not found");
  expect(ben.get("/api/sessions/" + ok.js()["id"].get<std::string>()), 404, "session not found");
  expect(ben.post("/api/sessions/" + ok.js()["id"].get<std::string>() + "/start"), 404, "session not found");
  EXPECT_EQ(ben.get("/api/runs").js()["total"], 0);
  // unknown routes and methods
  expect(c.get("/api/nothing"), 404, "no API route");
  expect(c.request(http::verb::put, "/api/runs"), 405, "not allowed");
  // still serving
  EXPECT_EQ(c.get("/healthz").status, 200);
  EXPECT_EQ(c.get("/api/runs/" + std::to_string(run_id)).status, 200);
}

TEST_F(ServerTest, AccessRulesAndLimits) {
  HttpClient anon(server->port());
  for (const char* t : {"/api/runs", "/api/sessions", "/api/users", "/api/presets", "/api/runs/1"})
    EXPECT_EQ(anon.get(t).status, 401) << t;
  HttpClient ana = client("ana", "ana-password");
  EXPECT_EQ(ana.get("/api/users").status, 403);
  EXPECT_EQ(ana.post("/api/users", json{{"username", "eve"}, {"password", "12345678"}, {"role", "admin"}}).status, 403);
  EXPECT_EQ(ana.get("/api/runs?owner=ben").status, 403);
  HttpClient root = client("root", "root-password");
  auto created = root.post("/api/users", json{{"username", "carla"}, {"password", "carla-password"}, {"role", "student"}});
  EXPECT_EQ(created.status, 201) << created.body;
  EXPECT_EQ(root.post("/api/users", json{{"username", "carla"}, {"password", "carla-password"}, {"role", "student"}}).status, 409);
  EXPECT_EQ(root.post("/api/users", json{{"username", "dan"}, {"password", "short"}, {"role", "student"}}).status, 400);
  EXPECT_EQ(root.get("/api/users").js()["users"].size(), 5u);

  // sessions per user
  json doc = three_seconds("cauca_pd_table4.json");
  std::vector<std::string> ids;
  for (int i = 0; i < server->options.max_sessions_per_user; ++i) {
    auto r = ana.post("/api/sessions", doc);
    ASSERT_EQ(r.status, 201);
    ids.push_back(r.js()["id"]);
  }
  auto over = ana.post("/api/sessions", doc);
  EXPECT_EQ(over.status, 429);
  EXPECT_NE(over.body.find("max_sessions_per_user"), std::string::npos);

  // the WebSocket upgrade checks the token and the Origin
  Viewer no_token(server->port(), ids[0], "");
  EXPECT_TRUE(no_token.handshake_error());
  EXPECT_EQ(no_token.handshake_status(), 401);
  Viewer bad_origin(server->port(), ids[0], ana.cookie, "http://evil.example");
  EXPECT_TRUE(bad_origin.handshake_error());
  EXPECT_EQ(bad_origin.handshake_status(), 403);
  HttpClient ben = client("ben", "ben-password");
  Viewer other(server->port(), ids[0], ben.cookie);
  EXPECT_EQ(other.handshake_status(), 404);
  Viewer own(server->port(), ids[0], ana.cookie, "http://127.0.0.1:" + std::to_string(server->port()));
  EXPECT_FALSE(own.handshake_error()) << own.handshake_error().message();

  // failed sign-ins past the free ones make the next try wait (429 with Retry-After), even with
  // the right password; security_test.cpp has the rest of the throttling
  HttpClient guess(server->port());
  for (int i = 0; i <= server->options.login_free_failures; ++i)
    EXPECT_EQ(guess.login("ben", "guess-" + std::to_string(i)).status, 401) << i;
  auto limited = guess.login("ben", "ben-password");
  EXPECT_EQ(limited.status, 429) << limited.body;
  EXPECT_EQ(limited.headers["Retry-After"], "1");
}

// A viewer that stops reading gets frames dropped (counted) and slows neither the session nor
// the other viewer of the same session.
TEST(ServerStreaming, ASlowViewerLosesFramesNotTheSessionOrOtherViewers) {
  maglev::server::ServerOptions o;
  o.ws_queue_frames = 4;
  o.ws_send_buffer_bytes = 4096;
  RunningServer server(o);
  server.add_user("ana", Role::student, "ana-password");
  HttpClient c(server.port());
  ASSERT_EQ(c.login("ana", "ana-password").status, 200);
  auto r = c.post("/api/sessions", three_seconds("cauca_pd_table4.json"));
  ASSERT_EQ(r.status, 201);
  const std::string id = r.js()["id"];
  Viewer good(server.port(), id, c.cookie);
  Viewer stalled(server.port(), id, c.cookie, "", 4096);   // never reads
  ASSERT_FALSE(good.handshake_error());
  ASSERT_FALSE(stalled.handshake_error());
  std::thread reader([&] { good.read_all(20.0); });
  ASSERT_EQ(c.post("/api/sessions/" + id + "/start").status, 200);
  reader.join();
  ASSERT_EQ(good.hello["next_sample"], 0) << good.hello.dump();
  std::uint64_t next = good.hello["next_sample"];
  for (auto [first, rows] : good.frames) {
    EXPECT_EQ(first, next);
    next = first + rows;
  }
  EXPECT_EQ(next, 3000u);
  EXPECT_EQ(good.dropped_reported, 0u);
  EXPECT_EQ(c.get("/api/sessions/" + id).js()["state"], "completed");
  const auto metrics = c.get("/metrics").body;
  const auto at = metrics.find("\nmaglev_frames_dropped_total ");
  ASSERT_NE(at, std::string::npos);
  EXPECT_GT(std::stol(metrics.substr(at + 29)), 10) << metrics.substr(at, 60);
}

// Faster than 1 kHz: 5 kHz for one second, every sample streamed and stored.
TEST_F(ServerTest, FiveKilohertzSessionStreamsEverySample) {
  HttpClient c = client("ana", "ana-password");
  json doc = three_seconds("quanser_cori_steps.json");
  doc["sample_time_s"] = 0.0002;
  doc["duration_s"] = 1.0;
  auto r = c.post("/api/sessions", doc);
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string id = r.js()["id"];
  Viewer v(server->port(), id, c.cookie);
  std::thread reader([&] { v.read_all(20.0); });
  ASSERT_EQ(c.post("/api/sessions/" + id + "/start").status, 200);
  reader.join();
  // frames start at the hello's next_sample: 0, since the viewer is registered before the 101
  // is written and the session starts after the handshake
  ASSERT_EQ(v.hello["next_sample"], 0) << v.hello.dump();
  std::uint64_t next = v.hello["next_sample"];
  for (auto [first, rows] : v.frames) {
    EXPECT_EQ(first, next);
    next = first + rows;
  }
  EXPECT_EQ(next, 5000u);
  EXPECT_EQ(v.hello["sample_time_s"], 0.0002);
  server->server().app().sessions().drain_store();
  auto run = c.get("/api/runs/" + std::to_string(r.js()["run_id"].get<long>())).js();
  EXPECT_EQ(run["samples_done"], 5000);
  EXPECT_EQ(run["outcome"], "completed");
}

// Requests are answered on handler threads, so a slow one (an argon2id check at the moderate
// cost, hundreds of milliseconds) does not hold up the frames that the network thread carries.
// With one network thread and the answers on it, each sign-in would stop the stream for as long
// as the hash takes; the bound is half of the fastest sign-in, so it holds on a loaded machine.
TEST(ServerThreads, SlowRequestsDoNotHoldUpTheStreams) {
  maglev::server::ServerOptions o;
  o.threads = 1;
  o.handler_threads = 1;
  RunningServer server(o);
  server.add_user("ana", Role::student, "ana-password");
  server.server().store().create_user(
      "slow", Role::student, maglev::server::hash_password("slow-password", maglev::server::HashCost::moderate), 0);
  HttpClient c(server.port());
  ASSERT_EQ(c.login("ana", "ana-password").status, 200);
  json doc = three_seconds("cauca_pd_table4.json");
  doc["duration_s"] = 6.0;
  auto r = c.post("/api/sessions", doc);
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string id = r.js()["id"];
  Viewer v(server.port(), id, c.cookie);
  ASSERT_FALSE(v.handshake_error());
  std::thread reader([&] { v.read_all(30.0); });
  ASSERT_EQ(c.post("/api/sessions/" + id + "/start").status, 200);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  using clock = std::chrono::steady_clock;
  const auto begin = clock::now();
  double fastest_s = 1e9;
  for (int i = 0; i < 3 && clock::now() - begin < std::chrono::seconds(4); ++i) {
    HttpClient slow(server.port());
    const auto t0 = clock::now();
    ASSERT_EQ(slow.login("slow", "slow-password").status, 200);
    fastest_s = std::min(fastest_s, std::chrono::duration<double>(clock::now() - t0).count());
  }
  const auto end = clock::now();
  reader.join();
  double widest_gap_s = 0.0;
  for (size_t k = 1; k < v.arrivals.size(); ++k)
    if (v.arrivals[k] > begin && v.arrivals[k - 1] < end)
      widest_gap_s = std::max(widest_gap_s, std::chrono::duration<double>(v.arrivals[k] - v.arrivals[k - 1]).count());
  std::printf("fastest moderate sign-in %.3f s, widest gap between frames meanwhile %.3f s\n", fastest_s, widest_gap_s);
  EXPECT_GT(fastest_s, 0.05) << "the moderate hash is too fast here for the test to show anything";
  EXPECT_LT(widest_gap_s, 0.5 * fastest_s) << "fastest sign-in " << fastest_s << " s";
  // frames start at the hello's next_sample: 0, since the viewer is registered before the 101
  // is written and the session starts after the handshake
  ASSERT_EQ(v.hello["next_sample"], 0) << v.hello.dump();
  std::uint64_t next = v.hello["next_sample"];
  for (auto [first, rows] : v.frames) {
    EXPECT_EQ(first, next);
    next = first + rows;
  }
  EXPECT_EQ(next, 6000u);
}

// The server's threads carry names (top -H, perf), and the storage writer runs at writer_nice.
TEST(ServerThreads, NamedThreadsAndALowerPriorityWriter) {
  maglev::server::ServerOptions o;
  o.threads = 2;
  o.handler_threads = 3;
  o.scheduler_threads = 2;
  o.writer_nice = 7;
  RunningServer server(o);
  const std::vector<std::string> names = {"mlab-net-1", "mlab-http-0", "mlab-http-1", "mlab-http-2",
                                          "mlab-sched-0", "mlab-sched-1", "mlab-writer", "mlab-grading"};
  std::map<std::string, int> nice_of;   // thread name -> nice
  // The network threads start with run(), on the server's own thread: wait for them a little.
  for (int attempt = 0; attempt < 100; ++attempt) {
    nice_of.clear();
    for (const auto& task : std::filesystem::directory_iterator("/proc/self/task")) {
      std::ifstream comm(task.path() / "comm");
      std::string name;
      std::getline(comm, name);
      std::ifstream stat(task.path() / "stat");
      std::string line;
      std::getline(stat, line);
      if (line.rfind(')') == std::string::npos) continue;   // the thread ended meanwhile
      std::istringstream fields(line.substr(line.rfind(')') + 2));   // after "pid (comm) "
      std::string f;
      for (int k = 3; k <= 19; ++k) fields >> f;   // field 19 is the nice value
      nice_of[name] = std::stoi(f);
    }
    bool all = true;
    for (const auto& n : names) all = all && nice_of.count(n);
    if (all) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  for (const auto& n : names) EXPECT_TRUE(nice_of.count(n)) << n;
  EXPECT_EQ(nice_of["mlab-writer"], 7);
  EXPECT_EQ(nice_of["mlab-sched-0"], 0);
  EXPECT_EQ(nice_of["mlab-http-0"], 0);
}

TEST(ServerLimits, IdleSessionsStopAndOversizedWebSocketMessagesClose) {
  maglev::server::ServerOptions o;
  o.idle_timeout_s = 1.0;
  o.max_ws_message_bytes = 1024;
  RunningServer server(o);
  server.add_user("ana", Role::student, "ana-password");
  HttpClient c(server.port());
  ASSERT_EQ(c.login("ana", "ana-password").status, 200);
  auto r = c.post("/api/sessions", three_seconds("cauca_pd_table4.json"));
  ASSERT_EQ(r.status, 201);
  const std::string id = r.js()["id"];
  {
    // Over max_ws_message_bytes: the server closes that viewer's stream (long before 5 s).
    // On its own connection: a pong queued behind frames could otherwise be cut by that close.
    Viewer big(server.port(), id, c.cookie);
    ASSERT_FALSE(big.handshake_error());
    EXPECT_FALSE(big.send_text(std::string(4096, 'x')));
    const auto t0 = std::chrono::steady_clock::now();
    big.read_all(5.0);
    EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(4));
  }
  Viewer v(server.port(), id, c.cookie);
  ASSERT_FALSE(v.handshake_error());
  EXPECT_FALSE(v.send_text("ping"));
  v.read_all(5.0);   // ends when the session stops (idle), or after 5 s
  bool pong = false;
  for (const auto& t : v.texts) pong = pong || t == "{\"type\":\"pong\"}";
  EXPECT_TRUE(pong);
  // the session itself is unaffected by the closed viewer, and stops when idle
  std::this_thread::sleep_for(std::chrono::milliseconds(1600));
  auto st = c.get("/api/sessions/" + id).js();
  EXPECT_EQ(st["state"], "stopped");
  EXPECT_NE(st["reason"].get<std::string>().find("idle"), std::string::npos) << st.dump();
}

TEST_F(ServerTest, PresetsListParametersSimulationParametersAndPaperDesigns) {
  HttpClient c = client("ana", "ana-password");
  auto r = c.get("/api/presets");
  ASSERT_EQ(r.status, 200) << r.body;
  const json body = r.js();
  ASSERT_EQ(body["presets"].size(), 3u);
  for (const auto& p : body["presets"]) {
    EXPECT_FALSE(p["parameters"].empty()) << p["preset"];
    EXPECT_FALSE(p["simulation_parameters"].empty()) << p["preset"];
    EXPECT_FALSE(p["designs"].empty()) << p["preset"];
    for (const auto& q : p["parameters"]) EXPECT_TRUE(q["unit"].is_string() && q["min"].is_number());
  }
  EXPECT_EQ(body["max_session_s"], server->options.max_session_s);
}

// The page shows a design's gains and closed-loop poles before running: CORi's LQR with
// integral action read in SI gives the gains of the Foundation's known answer and its slow
// integral pole; read in mm (the paper design `cori`), PLANTS.md's gains.
TEST_F(ServerTest, ControllerPreviewGivesGainsAndPolesBeforeRunning) {
  HttpClient c = client("ana", "ana-password");
  auto mm = c.post("/api/controllers/preview",
                   json{{"plant", {{"preset", "quanser-maglev"}}},
                        {"controller", {{"type", "lqr-integral-observer"}, {"from_paper", "cori"}}},
                        {"sample_time_s", 0.001}});
  ASSERT_EQ(mm.status, 200) << mm.body;
  EXPECT_NEAR(mm.js()["design"]["K"][0].get<double>(), -29094.8, 0.5);
  EXPECT_NEAR(mm.js()["design"]["K"][3].get<double>(), 31622.8, 0.5);
  auto r = c.post("/api/controllers/preview",
                  json{{"plant", {{"preset", "quanser-maglev"}}},
                       {"controller", {{"type", "lqr-integral-observer"}, {"from_paper", "cori-si"}}},
                       {"sample_time_s", 0.001}});
  ASSERT_EQ(r.status, 200) << r.body;
  const json body = r.js();
  const auto& K = body["design"]["K"];
  ASSERT_EQ(K.size(), 4u);
  EXPECT_NEAR(K[0].get<double>(), -7236.9, 0.1);
  EXPECT_NEAR(K[1].get<double>(), 38.31, 0.01);
  EXPECT_NEAR(K[2].get<double>(), -155.14, 0.01);
  EXPECT_NEAR(K[3].get<double>(), 31.62, 0.01);
  double slowest = -1e9;
  for (const auto& p : body["design"]["closed_loop_poles"]) slowest = std::max(slowest, p[0].get<double>());
  EXPECT_NEAR(slowest, -0.0259, 1e-4);
  EXPECT_EQ(body["design"]["observer_poles"].size(), 2u);
  // a law without a design to show: the expanded parameters and the output range only
  auto pd = c.post("/api/controllers/preview", json{{"plant", {{"preset", "cauca-lowcost"}}},
                                                    {"controller", {{"type", "pd"}, {"from_paper", "table-4"}}}});
  ASSERT_EQ(pd.status, 200) << pd.body;
  EXPECT_TRUE(pd.js()["design"].is_null());
  EXPECT_EQ(pd.js()["output_max"], 1.0);
  // a bad weight is refused with its path
  auto bad = c.post("/api/controllers/preview",
                    json{{"plant", {{"preset", "quanser-maglev"}}},
                         {"controller", {{"type", "lqr-integral-observer"}, {"from_paper", "cori"}, {"parameters", {{"R", -1}}}}}});
  EXPECT_EQ(bad.status, 400);
  EXPECT_NE(bad.body.find("controller.parameters.R"), std::string::npos) << bad.body;
  HttpClient anon(server->port());
  EXPECT_EQ(anon.post("/api/controllers/preview", json::object()).status, 401);
}

// POST /api/design: the design views of a whole experiment, its refusals with their paths.
// (The numbers are checked in tests/config/design_views_test.cpp; here the route.)
TEST_F(ServerTest, DesignViewsOfAnExperimentBeforeRunning) {
  HttpClient c = client("ana", "ana-password");
  const json fl = {{"plant", {{"preset", "ecp-730"}}},
                   {"controller", {{"type", "feedback-linearization"}, {"from_paper", "paper"}}},
                   {"reference", {{"type", "constant"}, {"value_m", 0.02}}},
                   {"sample_time_s", 0.001},
                   {"duration_s", 3}};
  auto r = c.post("/api/design", json{{"experiment", fl}, {"locus", {{"parameter", "k2"}, {"points", 11}}}});
  ASSERT_EQ(r.status, 200) << r.body;
  const json v = r.js();
  EXPECT_EQ(v["loop"]["continuous"]["num"], json({100.0, 1344.0}));
  EXPECT_TRUE(v["margins"]["continuous"]["gain_margin_dB"].is_null());
  EXPECT_EQ(v["locus"]["parameter"], "k2");
  EXPECT_EQ(v["locus"]["values"].size(), 11u);
  EXPECT_EQ(v["prediction"]["t_s"].size(), 1501u) << "every second sample of 3000, and the last";
  EXPECT_EQ(v["experiment"]["controller"]["parameters"]["k1"], 1344.0);
  // refusals: the experiment's paths, the options' paths, the body's own
  json negative = fl;
  negative["sample_time_s"] = -1;
  auto bad = c.post("/api/design", json{{"experiment", negative}});
  EXPECT_EQ(bad.status, 400);
  EXPECT_NE(bad.body.find("sample_time_s"), std::string::npos) << bad.body;
  bad = c.post("/api/design", json{{"experiment", fl}, {"locus", {{"parameter", "Kp"}}}});
  EXPECT_EQ(bad.status, 400);
  EXPECT_NE(bad.body.find("locus.parameter"), std::string::npos) << bad.body;
  bad = c.post("/api/design", json{{"experiment", fl}, {"colour", 1}});
  EXPECT_EQ(bad.status, 400);
  EXPECT_NE(bad.body.find("colour"), std::string::npos) << bad.body;
  bad = c.post("/api/design", json::object());
  EXPECT_EQ(bad.status, 400);
  EXPECT_NE(bad.body.find("body.experiment"), std::string::npos) << bad.body;
  json open = fl;
  open["controller"] = {{"type", "open-loop"}, {"parameters", {{"profile", {{"type", "constant"}, {"value", 1.0}}}}}};
  bad = c.post("/api/design", json{{"experiment", open}});
  EXPECT_EQ(bad.status, 400);
  EXPECT_NE(bad.body.find("no linear design"), std::string::npos) << bad.body;
  HttpClient anon(server->port());
  EXPECT_EQ(anon.post("/api/design", json{{"experiment", fl}}).status, 401);
}

// The page builds its controller forms and checks from the parser's own table: every type with
// its parameters' limits (output limits within the actuator range) and the presets it is valid
// for; pole placement's gain and poles are previewed like LQR's.
TEST_F(ServerTest, PresetsPublishTheControllerParameterTableAndPolePlacementPreviews) {
  HttpClient c = client("ana", "ana-password");
  const json body = c.get("/api/presets").js();
  for (const auto& p : body["presets"]) {
    ASSERT_EQ(p["controllers"].size(), 10u) << p["preset"];
    EXPECT_TRUE(p["input"]["max"].is_number());
    for (const auto& t : p["controllers"]) {
      const bool fl = t["type"].get<std::string>().rfind("f", 0) == 0;
      EXPECT_EQ(t["valid"].get<bool>(), !fl || p["preset"] == "ecp-730") << t["type"];
      bool limits = false;
      for (const auto& q : t["parameters"])
        if (q["name"] == "output_max") limits = q["max"] == p["input"]["max"] && q["default"] == p["input"]["max"];
      EXPECT_TRUE(limits) << p["preset"] << " " << t["type"];
    }
  }
  auto r = c.post("/api/controllers/preview",
                  json{{"plant", {{"preset", "cauca-lowcost"}}},
                       {"controller", {{"type", "state-feedback"}, {"parameters", {{"poles", json::parse("[-80, [-60, 40], [-60, -40]]")}}}}}});
  ASSERT_EQ(r.status, 200) << r.body;
  const json design = r.js()["design"];
  double most_negative = 0.0;
  for (const auto& p : design["closed_loop_poles"]) most_negative = std::min(most_negative, p[0].get<double>());
  EXPECT_NEAR(most_negative, -80.0, 1e-6);
  EXPECT_EQ(design["K"].size(), 3u);
}

TEST_F(ServerTest, HealthMetricsAndStaticFiles) {
  HttpClient c(server->port());
  auto h = c.get("/healthz");
  ASSERT_EQ(h.status, 200);
  EXPECT_EQ(h.js()["status"], "ok");
  EXPECT_GE(h.js()["schema_version"].get<int>(), 1);
  c.get("/api/me");
  auto m = c.get("/metrics");
  ASSERT_EQ(m.status, 200);
  for (const char* name : {"maglev_sessions_live", "maglev_late_ticks_total", "maglev_frames_dropped_total",
                           "maglev_http_requests_total{method=\"GET\",route=\"/api/me\",status=\"401\"} 1",
                           "maglev_http_request_duration_seconds_bucket"})
    EXPECT_NE(m.body.find(name), std::string::npos) << name;
  // without web/dist: a page that says so
  auto root = c.get("/");
  EXPECT_EQ(root.status, 200);
  EXPECT_NE(root.body.find("not built"), std::string::npos);
  std::filesystem::create_directories(server->dir() + "/web/assets");
  std::ofstream(server->dir() + "/web/index.html") << "<!doctype html><title>lab</title>";
  std::ofstream(server->dir() + "/web/assets/app.js") << "console.log(1)";
  EXPECT_EQ(c.get("/").body, "<!doctype html><title>lab</title>");
  auto js = c.get("/assets/app.js");
  EXPECT_EQ(js.status, 200);
  EXPECT_EQ(js.headers["Content-Type"], "text/javascript; charset=utf-8");
  EXPECT_EQ(c.get("/assets/missing.js").status, 404);
}

// Every route of the server is in the OpenAPI document with its method, and every operation of
// the document is a route.
TEST(OpenApi, DocumentsEveryRouteAndNothingElse) {
  const auto& doc = maglev::server::openapi_document();
  EXPECT_EQ(doc["openapi"].get<std::string>().substr(0, 2), "3.");
  std::set<std::string> from_routes, from_doc;
  for (const auto& r : maglev::server::App::routes()) {
    std::string m(http::to_string(r.method));
    for (char& ch : m) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    from_routes.insert(m + " " + r.pattern);
  }
  for (auto& [path, ops] : doc["paths"].items())
    for (auto& [method, op] : ops.items()) {
      from_doc.insert(method + " " + path);
      EXPECT_TRUE(op.contains("responses")) << method << " " << path;
    }
  EXPECT_EQ(from_routes, from_doc);
}
