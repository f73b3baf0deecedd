// Faults: the real maglev-lab binary is killed with SIGKILL while 20 sessions run. After a
// restart the database passes PRAGMA integrity_check, every completed run is intact, and the
// interrupted runs are marked aborted with at most the last second of samples missing.
// Also: the first start creates the demo accounts and prints their passwords once.
#include "lab_client.h"
#include "server_process.h"

#include <gtest/gtest.h>

using namespace lab_test;


TEST(Crash, SigkillWhileTwentySessionsRunLosesAtMostTheLastSecond) {
  char tmpl[] = "/tmp/maglev-crash-test-XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  const std::string db = dir + "/data/lab.sqlite";   // the folder does not exist yet

  std::map<std::string, std::string> passwords;
  std::vector<long> completed_runs, interrupted_runs;
  std::map<long, long> samples_seen;   // run id → samples_done read just before the kill
  {
    ServerProcess first(db, dir + "/web");
    ASSERT_NE(first.port, 0) << "the server did not start";
    const std::regex demo("demo (instructor|student): user '([a-z]+)', password '([A-Za-z0-9]+)'");
    for (const auto& l : first.lines) {
      std::smatch m;
      if (std::regex_search(l, m, demo)) passwords[m[2]] = m[3];
    }
    ASSERT_EQ(passwords.size(), 2u) << "the demo accounts were not printed";
    HttpClient c(first.port);
    ASSERT_EQ(c.login("student", passwords["student"]).status, 200);

    // five short runs that complete before the crash
    std::vector<std::string> short_ids;
    for (int i = 0; i < 5; ++i) {
      auto r = c.post("/api/sessions", json{{"experiment", example_document("quanser_cori_steps.json", 0.5)}, {"start", true}});
      ASSERT_EQ(r.status, 201) << r.body;
      short_ids.push_back(r.js()["id"]);
      completed_runs.push_back(r.js()["run_id"]);
    }
    // twenty long ones that the crash interrupts
    std::vector<std::string> long_ids;
    for (int i = 0; i < 20; ++i) {
      auto r = c.post("/api/sessions", json{{"experiment", example_document("quanser_cori_steps.json", 60.0)}, {"start", true}});
      ASSERT_EQ(r.status, 201) << r.body;
      long_ids.push_back(r.js()["id"]);
      interrupted_runs.push_back(r.js()["run_id"]);
    }
    // wait until the short runs are stored as completed
    for (int tries = 0; tries < 200; ++tries) {
      auto list = c.get("/api/runs?outcome=completed").js();
      if (list["total"] == 5) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
    }
    ASSERT_EQ(c.get("/api/runs?outcome=completed").js()["total"], 5);
    std::this_thread::sleep_for(std::chrono::milliseconds(2500));
    for (size_t i = 0; i < long_ids.size(); ++i)
      samples_seen[interrupted_runs[i]] = c.get("/api/sessions/" + long_ids[i]).js()["samples_done"];
    first.kill_hard();
  }

  ServerProcess second(db, dir + "/web");
  ASSERT_NE(second.port, 0) << "the server did not restart";
  bool reported = false, reprinted = false;
  for (const auto& l : second.lines) {
    reported = reported || l.find("marked 20 run(s)") != std::string::npos;
    reprinted = reprinted || l.find("password") != std::string::npos;
  }
  EXPECT_TRUE(reported);
  EXPECT_FALSE(reprinted) << "demo passwords are printed only on the first start";

  HttpClient c(second.port);
  // the runs' owner reads them (an instructor reads only its courses' students' runs)
  ASSERT_EQ(c.login("student", passwords["student"]).status, 200);
  for (long id : completed_runs) {
    auto run = c.get("/api/runs/" + std::to_string(id)).js();
    EXPECT_EQ(run["outcome"], "completed");
    EXPECT_EQ(run["samples_done"], 500);
    auto csv = c.get("/api/runs/" + std::to_string(id) + "/trace.csv").body;
    EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 501);
    auto rep = c.post("/api/runs/" + std::to_string(id) + "/replay").js();
    EXPECT_TRUE(rep["matches"].get<bool>()) << rep.dump();
  }
  for (long id : interrupted_runs) {
    auto run = c.get("/api/runs/" + std::to_string(id)).js();
    EXPECT_EQ(run["outcome"], "aborted");
    const long stored = run["samples_done"];
    EXPECT_GE(stored, samples_seen[id] - 1000) << "run " << id << " lost more than a second";
    EXPECT_LE(stored, samples_seen[id] + 2000);
    auto tj = c.get("/api/runs/" + std::to_string(id) + "/trace.json").js();
    EXPECT_EQ(tj["rows"], stored);   // the samples it reports are the samples it has
  }
  EXPECT_EQ(second.terminate(), 0);

  auto store = maglev::server::open_sqlite_store(db, migrations_dir());
  EXPECT_EQ(store->integrity_check(), "ok");
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

// The administrator's account commands on the binary.
TEST(UsersCommand, CreateListResetPassword) {
  char tmpl[] = "/tmp/maglev-users-test-XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  const std::string base = std::string(MAGLEV_LAB_BIN) + " users --database " + dir + "/lab.sqlite --migrations " +
                           migrations_dir() + " --password-cost minimal ";
  auto run = run_command;
  int st = 0;
  auto out = run(base + "create alice student", &st);
  EXPECT_EQ(st, 0) << out;
  EXPECT_NE(out.find("created student 'alice' with password '"), std::string::npos) << out;
  out = run("MAGLEV_PASSWORD=prof-password-1 " + base + "create prof instructor", &st);
  EXPECT_EQ(st, 0) << out;
  out = run(base + "create alice student", &st);
  EXPECT_NE(st, 0);
  EXPECT_NE(out.find("exists already"), std::string::npos) << out;
  out = run(base + "create bob wizard", &st);
  EXPECT_NE(out.find("role 'wizard' must be student, instructor or admin"), std::string::npos) << out;
  out = run(base + "create 'bad name' student", &st);
  EXPECT_NE(out.find("may contain only"), std::string::npos) << out;
  out = run(base + "list", &st);
  EXPECT_EQ(st, 0);
  EXPECT_NE(out.find("alice\tstudent"), std::string::npos) << out;
  EXPECT_NE(out.find("prof\tinstructor"), std::string::npos) << out;
  out = run("MAGLEV_PASSWORD=new-password-2 " + base + "reset-password alice", &st);
  EXPECT_EQ(st, 0) << out;
  auto store = maglev::server::open_sqlite_store(dir + "/lab.sqlite", migrations_dir());
  EXPECT_TRUE(maglev::server::verify_password(store->find_user("alice")->password_hash, "new-password-2"));
  EXPECT_TRUE(maglev::server::verify_password(store->find_user("prof")->password_hash, "prof-password-1"));
  out = run(base + "reset-password nobody", &st);
  EXPECT_NE(out.find("no user 'nobody'"), std::string::npos) << out;
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}
