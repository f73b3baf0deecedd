// The registry of rig stations (docs/rig-station.md, issue 18's first part): an admin registers a
// station and gets its token once, only the token's hash is kept, names are checked and never
// reused, a revoked station's token signs nothing in; the same through the command line.
#include "lab_client.h"

#include "maglev/server/auth.h"
#include "maglev/server/station_store.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

using namespace lab_test;
using maglev::server::Role;

TEST(Stations, AnAdminRegistersListsAndRevokesAStationWhoseTokenIsShownOnce) {
  RunningServer s;
  s.add_user("root", Role::admin, "admin-password-1");
  s.add_user("prof", Role::instructor, "prof-password-1");
  HttpClient admin(s.port()), prof(s.port());
  ASSERT_EQ(admin.login("root", "admin-password-1").status, 200);
  ASSERT_EQ(prof.login("prof", "prof-password-1").status, 200);

  EXPECT_EQ(prof.post("/api/admin/stations", json{{"name", "lab-b"}}).status, 403) << "admins only";
  EXPECT_EQ(prof.get("/api/admin/stations").status, 403);
  for (const char* bad : {"", "Lab-B", "lab b", "-lab", "a/b", "labor-labor-labor-labor-labor-labor-labor-x"}) {
    const auto r = admin.post("/api/admin/stations", json{{"name", bad}});
    EXPECT_EQ(r.status, 400) << bad;
    EXPECT_NE(r.body.find("body.name"), std::string::npos) << r.body;
  }
  EXPECT_TRUE(s.server().store().stations().list_stations().empty()) << "nothing made by a refusal";

  const auto made = admin.post("/api/admin/stations", json{{"name", "lab-b"}});
  ASSERT_EQ(made.status, 201) << made.body;
  const std::string token = made.js()["token"];
  EXPECT_EQ(token.rfind("mls_", 0), 0u);
  EXPECT_GE(token.size(), 40u);
  EXPECT_EQ(made.js()["state"], "never_connected");
  EXPECT_EQ(admin.post("/api/admin/stations", json{{"name", "lab-b"}}).status, 409);

  const auto list = admin.get("/api/admin/stations");
  ASSERT_EQ(list.status, 200);
  ASSERT_EQ(list.js()["stations"].size(), 1u);
  EXPECT_FALSE(list.js()["stations"][0].contains("token")) << "the token is shown once";
  EXPECT_EQ(list.body.find(token), std::string::npos);

  auto& stations = s.server().store().stations();
  const auto found = stations.station_of_token(maglev::server::token_hash(token));
  ASSERT_TRUE(found);
  EXPECT_EQ(found->name, "lab-b");
  EXPECT_FALSE(stations.station_of_token(token)) << "only its hash is kept";
  EXPECT_FALSE(stations.station_of_token(maglev::server::token_hash(token + "x")));

  const auto id = std::to_string(made.js()["id"].get<std::int64_t>());
  const auto revoked = admin.del("/api/admin/stations/" + id);
  ASSERT_EQ(revoked.status, 200) << revoked.body;
  EXPECT_EQ(revoked.js()["state"], "revoked");
  EXPECT_FALSE(stations.station_of_token(maglev::server::token_hash(token))) << "a revoked token signs nothing in";
  EXPECT_EQ(admin.del("/api/admin/stations/" + id).status, 404);
  EXPECT_EQ(admin.post("/api/admin/stations", json{{"name", "lab-b"}}).status, 409) << "names are never reused";
}

TEST(StationsCommand, AddListRevoke) {
  char tmpl[] = "/tmp/maglev-stations-test-XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  const std::string base =
      std::string(MAGLEV_LAB_BIN) + " stations --database " + dir + "/lab.sqlite --migrations " + migrations_dir() + " ";
  auto run = run_command;
  int st = 0;
  auto out = run(base + "add room-101", &st);
  ASSERT_EQ(st, 0) << out;
  const auto at = out.find("mls_");
  ASSERT_NE(at, std::string::npos) << out;
  const std::string token = out.substr(at, out.find('\n', at) - at);
  out = run(base + "add Room101", &st);
  EXPECT_NE(st, 0);
  EXPECT_NE(out.find("may hold only a-z"), std::string::npos) << out;
  out = run(base + "add room-101", &st);
  EXPECT_NE(st, 0);
  EXPECT_NE(out.find("already registered"), std::string::npos) << out;
  out = run(base + "list", &st);
  EXPECT_EQ(st, 0);
  EXPECT_NE(out.find("room-101\tregistered"), std::string::npos) << out;
  EXPECT_EQ(out.find(token), std::string::npos) << "list never shows a token";
  {
    auto store = maglev::server::open_sqlite_store(dir + "/lab.sqlite", migrations_dir());
    EXPECT_TRUE(store->stations().station_of_token(maglev::server::token_hash(token)));
  }
  out = run(base + "revoke room-101", &st);
  EXPECT_EQ(st, 0) << out;
  out = run(base + "revoke room-101", &st);
  EXPECT_NE(st, 0);
  EXPECT_NE(out.find("no live station"), std::string::npos) << out;
  {
    auto store = maglev::server::open_sqlite_store(dir + "/lab.sqlite", migrations_dir());
    EXPECT_FALSE(store->stations().station_of_token(maglev::server::token_hash(token)));
  }
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}
