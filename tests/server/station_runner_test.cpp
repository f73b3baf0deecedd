// The rig station's spool (server/station_runner.h, docs/rig-station.md): a message stays in it
// until the server acknowledges its seq and is sent again after every reconnect until then; one
// spool is one station's; a run the station was running when it stopped ends as a fault with the
// samples it had spooled when the station starts again. (Sessions on real rigs through a station:
// tests/server/rig/station_session_test.cpp.)
#include "maglev/server/station_runner.h"
#include "maglev/rig/rig_config.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sqlite3.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <thread>
#include <unistd.h>

using nlohmann::json;
using maglev::server::StationRunner;
using maglev::server::StationRunnerOptions;

namespace {

struct Captured {
  std::mutex mutex;
  std::vector<json> messages;
  StationRunner::Send sink() {
    return [this](std::string text) {
      std::lock_guard lock(mutex);
      messages.push_back(json::parse(text));
    };
  }
  // The messages with a seq (about runs), waiting up to 5 s for at least n of them.
  std::vector<json> runs(std::size_t n) {
    for (int i = 0; i < 500; ++i) {
      {
        std::lock_guard lock(mutex);
        std::vector<json> out;
        for (const auto& m : messages)
          if (m.contains("seq")) out.push_back(m);
        if (out.size() >= n) return out;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    std::lock_guard lock(mutex);
    std::vector<json> out;
    for (const auto& m : messages)
      if (m.contains("seq")) out.push_back(m);
    return out;
  }
};

struct Dir {
  std::filesystem::path path;
  Dir() {
    char tmpl[] = "/tmp/maglev-spool-test-XXXXXX";
    path = mkdtemp(tmpl);
  }
  ~Dir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
};

StationRunnerOptions options_for(const std::filesystem::path& spool) {
  StationRunnerOptions o;
  o.spool = spool;
  o.log = [](const std::string&) {};
  return o;
}

template <class P>
bool eventually(P pred) {
  for (int i = 0; i < 500; ++i) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return pred();
}

}  // namespace

// A start the station cannot run (no such rig) comes back as a fault; the message is sent again
// on every new link until the server acknowledges it, and never after.
TEST(StationSpool, AMessageIsSentAgainOnEveryLinkUntilItIsAcknowledged) {
  Dir d;
  StationRunner station({}, options_for(d.path / "spool.sqlite"));
  Captured first;
  station.link_up(first.sink());
  EXPECT_EQ(station.on_message(json{{"type", "start"}, {"run", 7}, {"session", "s"}, {"rig", "nope"}, {"document", json::object()}}.dump()), "");
  auto got = first.runs(1);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0]["type"], "ended");
  EXPECT_EQ(got[0]["run"], 7);
  EXPECT_EQ(got[0]["outcome"], "fault");
  EXPECT_NE(got[0]["reason"].get<std::string>().find("no rig nope"), std::string::npos) << got[0].dump();
  const auto seq = got[0]["seq"].get<std::int64_t>();
  EXPECT_EQ(station.spooled(), 1);
  // a repeated start (after a reconnect) is not run twice
  station.on_message(json{{"type", "start"}, {"run", 7}, {"session", "s"}, {"rig", "nope"}, {"document", json::object()}}.dump());
  station.link_down();
  Captured second;
  station.link_up(second.sink());
  got = second.runs(1);
  ASSERT_EQ(got.size(), 1u) << "sent again, once";
  EXPECT_EQ(got[0]["seq"], seq);
  EXPECT_EQ(station.on_message(json{{"type", "ack"}, {"seq", seq}}.dump()), "");
  EXPECT_TRUE(eventually([&] { return station.spooled() == 0; }));
  station.link_down();
  Captured third;
  station.link_up(third.sink());
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  EXPECT_TRUE(third.runs(0).empty()) << "an acknowledged message is gone";
  // what the server sends is checked
  EXPECT_NE(station.on_message("[1]"), "");
  EXPECT_NE(station.on_message(std::string(100000, '[') + std::string(100000, ']')).find("not JSON the station reads"),
            std::string::npos);
  EXPECT_NE(station.on_message(json{{"type", "ack"}}.dump()), "");
  EXPECT_NE(station.on_message(json{{"type", "launch"}, {"run", 1}}.dump()), "");
}

// One spool is one station's: a second station on the same file stops at once, saying why.
TEST(StationSpool, ASecondStationOnTheSameSpoolIsRefused) {
  Dir d;
  StationRunner first({}, options_for(d.path / "spool.sqlite"));
  try {
    StationRunner second({}, options_for(d.path / "spool.sqlite"));
    ADD_FAILURE() << "two stations share one spool";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("in use by another rig station"), std::string::npos) << e.what();
  }
}

// The station stopped (killed) while a run was live: when it starts again the run's end goes
// up as a fault, with the samples it had spooled, after what was spooled before it.
TEST(StationSpool, ARunLiveWhenTheStationStoppedEndsAsAFaultWhenItStartsAgain) {
  Dir d;
  const auto spool = d.path / "spool.sqlite";
  { StationRunner made({}, options_for(spool)); }   // the spool's tables
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(spool.c_str(), &db), SQLITE_OK);
    const json started = {{"type", "started"}, {"seq", 1}, {"run", 9}, {"sample", 0}};
    const json chunk = {{"type", "chunk"}, {"seq", 2}, {"run", 9}, {"first", 0}, {"count", 50}, {"columns", 1},
                        {"data", std::string(536, 'A') + "=="}};
    const std::string sql = "INSERT INTO outbox (seq, run, kind, samples_to, body) VALUES (1, 9, 'started', 0, '" + started.dump() +
                            "'), (2, 9, 'chunk', 50, '" + chunk.dump() + "'); INSERT INTO runs (run) VALUES (9);";
    ASSERT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
    sqlite3_close(db);
  }
  auto again = std::make_unique<StationRunner>(std::vector<maglev::rig::RigConfig>{}, options_for(spool));
  Captured c;
  again->link_up(c.sink());
  const auto got = c.runs(3);
  ASSERT_EQ(got.size(), 3u);
  EXPECT_EQ(got[0]["type"], "started");
  EXPECT_EQ(got[1]["type"], "chunk");
  EXPECT_EQ(got[2]["type"], "ended");
  EXPECT_EQ(got[2]["outcome"], "fault");
  EXPECT_EQ(got[2]["samples"], 50);
  EXPECT_NE(got[2]["reason"].get<std::string>().find("stopped while the run was live"), std::string::npos);
  EXPECT_GT(got[2]["seq"].get<long>(), 2);
  // its end acknowledged, the run is done: a later start of the station says nothing of it
  for (const auto& m : got) again->on_message(json{{"type", "ack"}, {"seq", m["seq"]}}.dump());
  EXPECT_TRUE(eventually([&] { return again->spooled() == 0; }));
  again.reset();
  StationRunner third({}, options_for(spool));
  Captured t;
  third.link_up(t.sink());
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  EXPECT_TRUE(t.runs(0).empty());
}

// A start for a rig that is offline at the station, and a stop for a run the station never
// started (its start lost with a link), come back at once as the run's end, a fault saying why:
// the session at the server does not wait for ever.
TEST(StationSpool, AStartOnAnOfflineRigAndAStopOfAnUnknownRunAreAnsweredWithTheirEnd) {
  Dir d;
  maglev::rig::RigConfig rig;
  rig.id = "cauca-1";
  rig.device = (d.path / "no-such-tty").string();
  rig.preset = "cauca-lowcost";
  StationRunner station({rig}, options_for(d.path / "spool.sqlite"));
  Captured c;
  station.link_up(c.sink());
  EXPECT_TRUE(eventually([&] { return station.rigs_message()["rigs"][0]["state"] == "offline"; }));
  EXPECT_EQ(station.on_message(json{{"type", "start"}, {"run", 3}, {"session", "s"}, {"rig", "cauca-1"}, {"document", json::object()}}.dump()), "");
  EXPECT_EQ(station.on_message(json{{"type", "stop"}, {"run", 4}, {"reason", "stopped by user"}}.dump()), "");
  const auto got = c.runs(2);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0]["run"], 3);
  EXPECT_EQ(got[0]["outcome"], "fault");
  EXPECT_NE(got[0]["reason"].get<std::string>().find("offline"), std::string::npos) << got[0].dump();
  EXPECT_EQ(got[1]["run"], 4);
  EXPECT_EQ(got[1]["outcome"], "fault");
  EXPECT_NE(got[1]["reason"].get<std::string>().find("never arrived"), std::string::npos) << got[1].dump();
  // the rigs message says why the rig is offline
  const json rigs = station.rigs_message();
  EXPECT_NE(rigs["rigs"][0]["reason"].get<std::string>().find("no-such-tty"), std::string::npos) << rigs.dump();
}
