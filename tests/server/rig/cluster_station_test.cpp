// A rig station in a cluster (docs/scale-out.md, "Rig stations and physical rigs"): two lab
// servers on one PostgreSQL database behind nginx, and a real `maglev-lab rig-station` with its
// rig on maglev-rig-emulator, connected through nginx like the students. Every server lists the
// station's rig as its link's holder describes it; the rig's queue is the database's, so when
// the server holding the link is SIGKILLed the station's next link (to the survivor, once the
// dead server's lease ran out) finds the same queue: the holder keeps the slot and runs on the
// rig. Loopback only; every wait is bounded.
#include "nginx_process.h"
#include "postgresql.h"
#include "server_process.h"
#include "station_process.h"

#include "maglev/server/auth.h"
#include "maglev/server/cluster_store.h"
#include "maglev/server/station_store.h"
#include "maglev/server/store.h"
#include "maglev/server/wall_clock.h"

#include <gtest/gtest.h>

using namespace lab_test;
using maglev::server::Role;

namespace {

constexpr double kLeaseS = 1.5;

// The rig as the server on `port` lists it to `cookie`'s user (GET /api/rigs, not GET
// /api/rigs/{id}: the list is what is gathered from the servers).
json listed(unsigned short port, const std::string& cookie, const std::string& rig) {
  HttpClient c(port);
  c.cookie = cookie;
  const auto r = c.get("/api/rigs");
  for (const auto& entry : r.js().value("rigs", json::array()))
    if (entry.value("id", "") == rig) return entry;
  return nullptr;
}

TEST(ClusterStation, EveryServerListsTheStationsRigAndItsQueueOutlivesTheServerHoldingTheLink) {
  PostgresDatabase db;
  const std::string web = temp_dir("web"), dir = temp_dir("station");
  auto store = maglev::server::open_store(db.url(), migrations_dir());
  store->create_user("ana", Role::student, maglev::server::hash_password("pw-ana-123", maglev::server::HashCost::minimal), 0);
  store->create_user("ben", Role::student, maglev::server::hash_password("pw-ben-123", maglev::server::HashCost::minimal), 0);
  const std::string token = "mls_" + maglev::server::new_token();
  store->stations().create_station("room-1", maglev::server::token_hash(token), 0);
  const std::vector<std::string> cluster = {"--lease-s", std::to_string(kLeaseS), "--trusted-proxies", "127.0.0.1"};
  auto with_id = [&](const std::string& id) {
    auto args = cluster;
    args.insert(args.begin(), {"--server-id", id});
    return args;
  };
  std::map<std::string, std::unique_ptr<ServerProcess>> servers;
  servers["a"] = std::make_unique<ServerProcess>(db.url(), web, 30.0, with_id("a"));
  servers["b"] = std::make_unique<ServerProcess>(db.url(), web, 30.0, with_id("b"));
  ASSERT_GT(servers["a"]->port, 0);
  ASSERT_GT(servers["b"]->port, 0);
  Nginx nginx({servers["a"]->port, servers["b"]->port});
  maglev::rig::Emulator emu(emulator_options("cauca-1"));
  emu.start();
  StationProcess station(dir, "room-1", "ws://127.0.0.1:" + std::to_string(nginx.port), token, "cauca-1", emu.pty_path());
  HttpClient ana(nginx.port), ben(nginx.port);
  ASSERT_EQ(ana.login("ana", "pw-ana-123").status, 200);
  ASSERT_EQ(ben.login("ben", "pw-ben-123").status, 200);
  const std::string rig = "cauca-1@room-1";
  ASSERT_FALSE(wait_rig(ana, rig, "online").is_null()) << station.log_text();

  // Both servers list it online, the one without the link too (it asks the holder).
  const auto link = store->cluster().station_link_holder("room-1", maglev::server::unix_ms());
  ASSERT_TRUE(link);
  const std::string holder = link->id, survivor = holder == "a" ? "b" : "a";
  for (const auto& [id, server] : servers) {
    const json r = listed(server->port, ana.cookie, rig);
    ASSERT_FALSE(r.is_null()) << "server " << id << " does not list " << rig;
    EXPECT_EQ(r["state"], "online") << "server " << id << ": " << r;
  }

  // Ana holds the slot, Ben waits: asked through nginx, so on either server.
  auto q = ana.post("/api/rigs/" + rig + "/queue", json::object());
  ASSERT_EQ(q.status, 200) << q.body;
  EXPECT_EQ(q.js()["position"], 0);
  q = ben.post("/api/rigs/" + rig + "/queue", json::object());
  ASSERT_EQ(q.status, 200) << q.body;
  EXPECT_EQ(q.js()["position"], 1);

  // The link's holder dies. The station's next link reaches the survivor once the dead lease ran out.
  servers[holder]->kill_hard();
  const unsigned short alive = servers[survivor]->port;
  json after;
  for (int i = 0; i < 300; ++i) {
    after = listed(alive, ana.cookie, rig);
    if (after.is_object() && after.value("state", "") == "busy") break;   // online, and held by Ana
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_TRUE(after.is_object() && after.value("state", "") == "busy") << after << "\n" << station.log_text();
  const auto moved = store->cluster().station_link_holder("room-1", maglev::server::unix_ms());
  ASSERT_TRUE(moved);
  EXPECT_EQ(moved->id, survivor);
  // The same queue: Ana still holds the slot (its time goes on), Ben is next.
  EXPECT_EQ(after["you_hold"], true) << after;
  EXPECT_GT(after["slot_remaining_s"].get<double>(), 0.0);
  EXPECT_EQ(listed(alive, ben.cookie, rig)["position"], 1);

  // And she runs on the rig through the survivor: a 1 s run, completed and stored.
  HttpClient on_survivor(alive);
  on_survivor.cookie = ana.cookie;
  const auto s = on_survivor.post(
      "/api/sessions", json{{"experiment", example_document("cauca_pd_table4.json", 1.0)}, {"rig", rig}, {"start", true}});
  ASSERT_EQ(s.status, 201) << s.body;
  const auto run = s.js()["run_id"].get<std::int64_t>();
  json stored;
  for (int i = 0; i < 200; ++i) {
    stored = on_survivor.get("/api/runs/" + std::to_string(run)).js();
    if (stored.value("outcome", "running") != "running") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_EQ(stored.value("outcome", ""), "completed") << stored;
  // She gives the slot up: Ben holds it.
  ASSERT_EQ(on_survivor.request(boost::beast::http::verb::delete_, "/api/rigs/" + rig + "/queue").status, 200);
  EXPECT_EQ(listed(alive, ben.cookie, rig)["you_hold"], true);

  std::error_code ec;
  std::filesystem::remove_all(web, ec);
  std::filesystem::remove_all(dir, ec);
}

}  // namespace
