// Runs stored before seed 002's designs were read in the paper's units (docs/replication.md) still
// replay bit for bit: tests/server/fixtures/quanser-paper-designs-in-si.sqlite holds two 0.6 s
// runs made by the server of commit a7620ae, when `cori` and `crem` were the SI reading (CORi
// Q = [100, 1, 1, 1000], CREM Q = [1000, 1, 1]). Their stored documents carry those weights
// beside "from_paper", so today's server, whose `cori` and `crem` are the mm reading, rebuilds
// the same controllers from them and reproduces every stored sample.
#include "lab_client.h"

#include <gtest/gtest.h>

#include <filesystem>

using namespace lab_test;

TEST(StoredReplay, RunsOfTheSiReadingOfSeed002ReplayBitForBit) {
  char tmpl[] = "/tmp/maglev-stored-replay-XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  const std::string db = dir + "/lab.sqlite";
  std::filesystem::copy_file(std::string(MAGLEV_SOURCE_DIR) + "/tests/server/fixtures/quanser-paper-designs-in-si.sqlite", db);
  {
    maglev::server::ServerOptions o;
    o.database = db;
    RunningServer s(o);
    HttpClient c(s.port());
    ASSERT_EQ(c.login("ana", "ana-password-1").status, 200);
    struct Case {
      int run;
      const char* type;
      const char* design;
      json Q;
    };
    for (const Case& k : {Case{1, "lqr-integral-observer", "cori", {100.0, 1.0, 1.0, 1000.0}},
                          Case{2, "state-feedback", "crem", {1000.0, 1.0, 1.0}}}) {
      const auto run = c.get("/api/runs/" + std::to_string(k.run));
      ASSERT_EQ(run.status, 200) << run.body;
      const json controller = run.js()["document"]["controller"];
      EXPECT_EQ(controller["type"], k.type);
      EXPECT_EQ(controller["from_paper"], k.design);
      EXPECT_EQ(controller["parameters"]["Q"], k.Q) << "stored with the SI weights";
      const auto rep = c.post("/api/runs/" + std::to_string(k.run) + "/replay");
      ASSERT_EQ(rep.status, 200) << rep.body;
      EXPECT_TRUE(rep.js()["matches"].get<bool>()) << rep.body;
      EXPECT_EQ(rep.js()["samples_replayed"], 600) << rep.body;
      // The same document today without its weights is today's design: another run.
      json today = run.js()["document"];
      today["controller"]["parameters"].erase("Q");
      const auto fresh = c.post("/api/sessions", json{{"experiment", today}});
      ASSERT_EQ(fresh.status, 201) << fresh.body;
      EXPECT_NE(fresh.js()["controller"]["parameters"]["Q"], k.Q);
    }
  }
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}
