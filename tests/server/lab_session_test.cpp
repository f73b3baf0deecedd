// A lab session (lab_session.h) on its own, driven by hand instead of by the scheduler or a
// rig station:
//   - on a remote source (a rig station's rig, the test playing the station): the start, stops
//     and changes go down to the station, its rows are recorded in order (a repeated row once, a
//     gap never), a change is checked here and takes effect at the sample the station reports,
//     the session cannot pause, and the station's upload, not the session, stores the run;
//   - on the twin, ticked by hand: nothing happens before start, a tick takes every sample that
//     is due on the wall clock and no more, and an untouched created session stops when idle.
#include "lab_client.h"

#include "maglev/server/lab_session.h"
#include "maglev/server/session_manager.h"
#include "maglev/sim/simulated_rig.h"
#include "station_source.h"

#include <gtest/gtest.h>

#include <condition_variable>
#include <cstring>
#include <fstream>
#include <thread>

using namespace maglev;
using namespace maglev::server;
using nlohmann::json;
using namespace std::chrono_literals;

namespace {

json document(double duration_s) {
  std::ifstream in(std::string(MAGLEV_SOURCE_DIR) + "/examples/cauca_pd_table4.json");
  json doc = json::parse(in);
  doc["duration_s"] = duration_s;
  return doc;
}

config::Experiment experiment(double duration_s) {
  return config::parse_experiment(document(duration_s), sim::parse_options());
}

// What a session sent its station, the test playing the station.
struct Downlink {
  std::mutex mutex;
  std::vector<json> sent;
  bool reachable = true;
  void push(json j) {
    std::lock_guard lock(mutex);
    sent.push_back(std::move(j));
  }
  std::vector<json> all() {
    std::lock_guard lock(mutex);
    return sent;
  }
};

class RemoteSource final : public SampleSource {
 public:
  RemoteSource(double sample_time_s, Downlink& down) : plant_(std::make_unique<StationPlant>(sample_time_s)), down_(down) {}
  Pacing pacing() const override { return Pacing::remote; }
  std::string rig_id() const override { return "r1@st"; }
  std::unique_ptr<control::Plant> take_plant() override { return std::move(plant_); }
  std::optional<std::pair<double, double>> command_range() const override { return std::pair{0.0, 0.8}; }
  std::string pause_refusal() const override { return "the station's rig cannot pause"; }
  bool remote_start(std::int64_t run, const std::string&, const json& document, std::int64_t, std::int64_t,
                    std::weak_ptr<LabSession>) override {
    down_.push({{"type", "start"}, {"run", run}, {"preset", document["plant"]["preset"]}});
    return down_.reachable;
  }
  void remote_stop(std::int64_t run, const std::string& reason) override {
    down_.push({{"type", "stop"}, {"run", run}, {"reason", reason}});
  }
  void remote_change(std::int64_t run, std::int64_t seq, const json& change) override {
    down_.push({{"type", "change"}, {"run", run}, {"change_seq", seq}, {"change", change}});
  }

 private:
  std::unique_ptr<control::Plant> plant_;
  Downlink& down_;
};

// Rows [first, first + n) as a station sends them: every column k + the row's sample.
std::vector<unsigned char> rows(std::size_t columns, long first, long n) {
  std::vector<unsigned char> out(columns * static_cast<std::size_t>(n) * 8);
  for (long r = 0; r < n; ++r)
    for (std::size_t c = 0; c < columns; ++c) {
      const double v = static_cast<double>(c) + static_cast<double>(first + r);
      std::memcpy(out.data() + (static_cast<std::size_t>(r) * columns + c) * 8, &v, 8);
    }
  return out;
}

template <class P>
bool eventually(P pred) {
  const auto end = std::chrono::steady_clock::now() + 20s;
  while (std::chrono::steady_clock::now() < end) {
    if (pred()) return true;
    std::this_thread::sleep_for(1ms);
  }
  return pred();
}

struct TestLab {
  TestLab() : store(open_sqlite_store(":memory:", lab_test::migrations_dir())) {
    ana = {store->create_user("ana", Role::student, "x", 0), "ana", Role::student, "x", 0};
  }
  std::unique_ptr<Store> store;
  ServerOptions options;
  ServerMetrics metrics;
  User ana;
};

}  // namespace

TEST(LabSession, OnARemoteSessionTheStationsRowsAreRecordedInOrderAndItsEndEndsIt) {
  TestLab lab;
  SessionManager sessions(*lab.store, lab.options, lab.metrics);
  Downlink down;
  auto ex = experiment(1.0);
  auto source = std::make_unique<RemoteSource>(ex.sample_time_s, down);
  auto s = sessions.create(lab.ana, std::move(ex), std::move(source), true);
  EXPECT_EQ(s->status()["rig"], "r1@st");
  auto sent = down.all();
  ASSERT_EQ(sent.size(), 1u);
  EXPECT_EQ(sent[0]["type"], "start");
  EXPECT_EQ(sent[0]["run"], s->run_id());
  const std::size_t cols = s->status()["columns"].size();
  auto r = rows(cols, 0, 10);
  s->remote_rows(0, 10, static_cast<std::int64_t>(cols), r.data());
  EXPECT_EQ(s->status()["samples_done"], 10);
  r = rows(cols, 5, 10);   // 5..9 again (a repeated upload), then 10..14
  s->remote_rows(5, 10, static_cast<std::int64_t>(cols), r.data());
  EXPECT_EQ(s->status()["samples_done"], 15);
  r = rows(cols, 20, 5);   // a gap: not recorded
  s->remote_rows(20, 5, static_cast<std::int64_t>(cols), r.data());
  EXPECT_EQ(s->status()["samples_done"], 15);
  r = rows(cols + 1, 15, 5);   // another width: not recorded
  s->remote_rows(15, 5, static_cast<std::int64_t>(cols + 1), r.data());
  EXPECT_EQ(s->status()["samples_done"], 15);

  const json stopping = s->stop("enough");
  EXPECT_EQ(stopping["stopping"], true);
  EXPECT_EQ(stopping["pending"], true);
  EXPECT_FALSE(stopping.contains("stop_at_sample")) << "the station chooses the sample";
  EXPECT_EQ(s->state(), SessionState::running);   // until the station reports its end
  sent = down.all();
  ASSERT_EQ(sent.size(), 2u);
  EXPECT_EQ(sent[1]["type"], "stop");
  EXPECT_EQ(sent[1]["reason"], "enough");
  s->stop("again");   // asked once
  EXPECT_EQ(down.all().size(), 2u);
  s->remote_ended("stopped", "enough", {{"rig_samples_received", 16}});
  EXPECT_EQ(s->state(), SessionState::stopped);
  EXPECT_EQ(s->end_reason(), "enough");
  sessions.drain_store();
  // the session stored nothing of it: the station's upload does (StationHub)
  const auto run = lab.store->get_run(s->run_id());
  ASSERT_TRUE(run);
  EXPECT_EQ(run->summary.outcome, "running");
  EXPECT_EQ(lab.store->trace_extent(s->run_id()).rows, 0);
}

TEST(LabSession, OnARemoteSessionAChangeIsCheckedHereAndInEffectFromTheStationsSample) {
  TestLab lab;
  SessionManager sessions(*lab.store, lab.options, lab.metrics);
  Downlink down;
  auto ex = experiment(1.0);
  auto source = std::make_unique<RemoteSource>(ex.sample_time_s, down);
  auto s = sessions.create(lab.ana, std::move(ex), std::move(source), false);
  try {
    s->change({{"reference", {{"value_m", 0.006}}}});
    ADD_FAILURE() << "a change before the start";
  } catch (const DomainError& e) {
    EXPECT_EQ(e.kind(), ErrorKind::conflict);
  }
  s->start();
  const std::size_t cols = s->status()["columns"].size();
  const auto r = rows(cols, 0, 5);
  s->remote_rows(0, 5, static_cast<std::int64_t>(cols), r.data());
  const json changed = s->change({{"reference", {{"value_m", 0.006}}}});
  EXPECT_EQ(changed["requested_at_sample"], 5);
  EXPECT_EQ(changed["pending"], true);
  EXPECT_EQ(changed["change_seq"], 1);
  EXPECT_FALSE(changed.contains("sample"));
  EXPECT_EQ(s->status()["reference"]["value_m"], 0.005);   // not in effect yet
  const auto sent = down.all();
  ASSERT_EQ(sent.size(), 2u);
  EXPECT_EQ(sent[1]["type"], "change");
  EXPECT_EQ(sent[1]["change_seq"], 1);
  EXPECT_EQ(sent[1]["change"], json({{"reference", {{"value_m", 0.006}}}}));
  // a bad change is refused here, naming the field, and nothing goes down
  EXPECT_THROW(s->change({{"reference", {{"value_m", "high"}}}}), config::ConfigError);
  EXPECT_EQ(down.all().size(), 2u);
  try {
    s->pause();
    ADD_FAILURE() << "a remote session paused";
  } catch (const DomainError& e) {
    EXPECT_EQ(e.kind(), ErrorKind::conflict);
    EXPECT_STREQ(e.what(), "the station's rig cannot pause");
  }
  s->remote_changed(7, changed, 1);
  EXPECT_EQ(s->status()["reference"]["value_m"], 0.006);
  s->remote_lost("the link to rig station st was lost");
  EXPECT_EQ(s->state(), SessionState::fault);
  EXPECT_NE(s->end_reason().find("link"), std::string::npos);
  sessions.drain_store();
  EXPECT_EQ(lab.store->get_run(s->run_id())->summary.outcome, "running") << "its end comes with the station's upload";
}

TEST(LabSession, ARemoteSessionWhoseStationCannotBeReachedEndsAsAStoredFault) {
  TestLab lab;
  SessionManager sessions(*lab.store, lab.options, lab.metrics);
  Downlink down;
  down.reachable = false;
  auto ex = experiment(1.0);
  auto source = std::make_unique<RemoteSource>(ex.sample_time_s, down);
  auto s = sessions.create(lab.ana, std::move(ex), std::move(source), true);
  EXPECT_EQ(s->state(), SessionState::fault);
  EXPECT_NE(s->end_reason().find("not connected"), std::string::npos) << s->end_reason();
  sessions.drain_store();
  const auto run = lab.store->get_run(s->run_id());
  ASSERT_TRUE(run);
  EXPECT_EQ(run->summary.outcome, "fault") << "never started on the station: the session stores its end";
}

// The twin, ticked by the test (no scheduler): a session built and admitted by hand.
struct HandTicked {
  explicit HandTicked(double duration_s, double idle_timeout_s = 300.0) {
    lab.options.idle_timeout_s = idle_timeout_s;
    writer = std::make_unique<StoreWriter>(*lab.store, lab.metrics, 0);
    auto ex = experiment(duration_s);
    auto source = twin_source(ex);
    session = std::make_shared<LabSession>(SessionContext{lab.options, lab.metrics, *writer}, std::move(ex),
                                           std::move(source));
    const RunCost cost = session->cost();
    const auto run_id = lab.store->create_run(session->run_start(lab.ana.id));
    session->admit("hand", lab.ana.id, run_id, TraceBudget::Lease(), cost.store_bytes);
    session->prepare();
  }
  TestLab lab;
  std::unique_ptr<StoreWriter> writer;
  std::shared_ptr<LabSession> session;
};

TEST(LabSession, OnTheTwinATickTakesTheSamplesDueOnTheWallClockAndNoMore) {
  HandTicked h(10.0);
  auto& s = *h.session;
  EXPECT_EQ(s.status()["rig"], "sim:cauca-lowcost");
  std::this_thread::sleep_for(20ms);
  s.tick(std::chrono::steady_clock::now());
  EXPECT_EQ(s.status()["samples_done"], 0);   // created: nothing is due
  const auto t0 = std::chrono::steady_clock::now();
  s.start();
  std::this_thread::sleep_for(30ms);
  s.tick(std::chrono::steady_clock::now());
  const double elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const long done = s.status()["samples_done"];
  EXPECT_GE(done, 31);                                          // ≥ 30 ms of 1 ms samples (and sample 0)
  EXPECT_LE(done, static_cast<long>(elapsed_s / 0.001) + 1);   // none before its time
  s.stop();
  h.writer->drain();
  EXPECT_EQ(h.lab.store->get_run(s.run_id())->summary.outcome, "stopped");
}

TEST(LabSession, OnTheTwinAnUntouchedCreatedSessionStopsWhenIdle) {
  HandTicked h(10.0, 0.05);
  auto& s = *h.session;
  s.tick(std::chrono::steady_clock::now());
  EXPECT_EQ(s.state(), SessionState::created);
  std::this_thread::sleep_for(80ms);
  s.tick(std::chrono::steady_clock::now());
  EXPECT_EQ(s.state(), SessionState::stopped);
  EXPECT_EQ(s.end_reason().rfind("idle for more than", 0), 0u) << s.end_reason();
  EXPECT_FALSE(s.forgettable(std::chrono::steady_clock::now()));   // kept a minute after its end
  EXPECT_TRUE(s.forgettable(std::chrono::steady_clock::now() + std::chrono::seconds(61)));
}
