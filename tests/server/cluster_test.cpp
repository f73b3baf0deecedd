// The servers of one database (cluster_store.h, docs/scale-out.md), on both engines: leases and
// reaping a dead server once (its runs aborted, its grading jobs queued again, its sessions
// forgotten), the per-user live-session limit across servers, and grading jobs claimed by two
// servers at once, none twice and none lost. The processes behind nginx: cluster_process_test.
#include "postgresql.h"
#include "test_paths.h"

#include "maglev/server/cluster.h"
#include "maglev/server/cluster_store.h"
#include "maglev/server/course_store.h"
#include "maglev/server/rig_manager.h"
#include "maglev/server/server_metrics.h"
#include "maglev/server/session_manager.h"
#include "maglev/server/station_store.h"
#include "maglev/server/store.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <map>
#include <mutex>
#include <set>
#include <thread>

using namespace maglev::server;
namespace fs = std::filesystem;

namespace {

fs::path migrations_dir() {
  if (const char* env = std::getenv("MAGLEV_MIGRATIONS"); env != nullptr && *env != '\0') return env;
  return fs::path(MAGLEV_SOURCE_DIR) / "migrations";
}

class ClusterOn : public ::testing::TestWithParam<lab_test::Engine> {
 protected:
  ClusterOn() {
    dir_ = fs::temp_directory_path() / ("maglev-cluster-" + std::to_string(::getpid()) + "-" + std::to_string(counter_++));
    fs::create_directories(dir_);
    db_.emplace(GetParam(), (dir_ / "lab.sqlite").string());
  }
  ~ClusterOn() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  // A store on the test's database: each one is another server's connections.
  std::unique_ptr<Store> open() { return open_store(db_->database(), migrations_dir()); }

  static RunStart run_on(std::int64_t owner, const std::string& server, const std::string& rig = "sim:cauca") {
    RunStart s;
    s.owner_id = owner;
    s.document = {{"preset", "cauca"}};
    s.preset = "cauca";
    s.controller_type = "pd";
    s.rig = rig;
    s.sample_time_s = 0.001;
    s.samples_planned = 1000;
    s.columns = {"t", "y"};
    s.started_at_ms = 1;
    s.software_version = "test";
    s.server_id = server;
    s.session_id = server + "-session";
    return s;
  }

  static inline std::atomic<int> counter_{0};
  fs::path dir_;
  std::optional<lab_test::EngineDatabase> db_;
};

TEST_P(ClusterOn, ADeadServerIsReapedOnceAndOnlyWhenItsLeaseRanOut) {
  auto store = open();
  auto& c = store->cluster();
  const auto ada = store->create_user("ada", Role::student, "h", 0);
  c.register_server({"a", "http://127.0.0.1:1", "test", 0, 1000});
  c.register_server({"b", "http://127.0.0.1:2", "test", 0, 5000});
  const auto run_a = store->create_run(run_on(ada, "a"));
  const auto run_b = store->create_run(run_on(ada, "b"));
  const auto station_run = store->create_run(run_on(ada, "a", "cauca-1@room-101"));   // ended by its station
  store->append_trace_chunk(run_a, {0, 3, std::vector<unsigned char>(3 * 2 * 8)});
  ASSERT_FALSE(c.add_live_session("s-a", "a", ada, 10, 500));
  ASSERT_FALSE(c.add_live_session("s-b", "b", ada, 10, 500));
  c.set_live_session_run("s-a", run_a);

  EXPECT_EQ(c.expired_servers(2000), std::vector<std::string>{"a"});
  const auto nothing = c.reap_server("b", "b is dead", 2000);   // its lease runs: not reaped
  EXPECT_EQ(nothing.runs_aborted + nothing.sessions, 0);
  const auto r = c.reap_server("a", "server a stopped answering", 2000);
  EXPECT_EQ(r.runs_aborted, 1);
  EXPECT_EQ(r.sessions, 1);
  const auto again = c.reap_server("a", "server a stopped answering", 2100);   // once only
  EXPECT_EQ(again.runs_aborted + again.sessions + again.jobs_requeued, 0);

  const auto a = store->get_run(run_a)->summary;
  EXPECT_EQ(a.outcome, "aborted");
  EXPECT_EQ(a.reason, "server a stopped answering");
  EXPECT_EQ(a.samples_done, 3);
  EXPECT_EQ(a.ended_at_ms, 2000);
  EXPECT_EQ(store->get_run(run_b)->summary.outcome, "running");
  EXPECT_EQ(store->get_run(station_run)->summary.outcome, "running");
  EXPECT_FALSE(c.find_live_session("s-a"));
  ASSERT_TRUE(c.find_live_session("s-b"));
  EXPECT_EQ(c.find_live_session("s-b")->internal_url, "http://127.0.0.1:2");
  ASSERT_TRUE(c.ended_session("a-session"));
  EXPECT_EQ(c.ended_session("a-session")->outcome, "aborted");
  EXPECT_FALSE(c.ended_session("b-session"));   // still running
  // A renewed lease keeps a server alive; a renewal of a reaped server says so.
  EXPECT_TRUE(c.renew_lease("b", 9000));
  EXPECT_FALSE(c.renew_lease("a", 9000));
  EXPECT_TRUE(c.expired_servers(6000).empty());
}

TEST_P(ClusterOn, TheLiveSessionLimitHoldsAcrossServersAndCountsOnlyLiveOnes) {
  auto one = open(), two = open();   // two servers' connections
  const auto ada = one->create_user("ada", Role::student, "h", 0);
  one->cluster().register_server({"a", "http://127.0.0.1:1", "test", 0, 10'000});
  two->cluster().register_server({"b", "http://127.0.0.1:2", "test", 0, 10'000});
  EXPECT_FALSE(one->cluster().add_live_session("1", "a", ada, 2, 100));
  EXPECT_FALSE(two->cluster().add_live_session("2", "b", ada, 2, 100));
  EXPECT_EQ(one->cluster().add_live_session("3", "a", ada, 2, 100), 2);   // the third on either server
  EXPECT_EQ(two->cluster().add_live_session("3", "b", ada, 2, 100), 2);
  EXPECT_FALSE(one->cluster().find_live_session("3"));
  two->cluster().end_live_session("2", 200);   // ended: no longer counted, still found
  EXPECT_TRUE(one->cluster().find_live_session("2"));
  EXPECT_FALSE(one->cluster().add_live_session("3", "a", ada, 2, 300));
  EXPECT_EQ(one->cluster().live_sessions(ada, 300).size(), 2u);
  // The sessions of a server whose lease ran out count no more (before it is even reaped).
  two->cluster().renew_lease("a", 400);
  EXPECT_FALSE(two->cluster().add_live_session("4", "b", ada, 2, 500));
  EXPECT_EQ(two->cluster().live_sessions(ada, 500).size(), 1u);

  // Many admissions at once from two servers: never past the limit.
  const auto bob = one->create_user("bob", Role::student, "h", 0);
  std::atomic<int> admitted{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      Store& s = t % 2 == 0 ? *one : *two;
      for (int i = 0; i < 5; ++i)
        if (!s.cluster().add_live_session("bob-" + std::to_string(t) + "-" + std::to_string(i), t % 2 == 0 ? "a" : "b",
                                          bob, 3, 100))
          ++admitted;
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(admitted, 3);
}

TEST_P(ClusterOn, TwoServersClaimingJobsAtOnceTakeEachOnceAndADeadOnesJobsComeBack) {
  auto one = open(), two = open();
  const auto prof = one->create_user("prof", Role::instructor, "h", 0);
  one->cluster().register_server({"a", "http://127.0.0.1:1", "test", 0, 10'000});
  two->cluster().register_server({"b", "http://127.0.0.1:2", "test", 0, 10'000});
  const auto course = one->courses().create_course("c", prof, [] { return std::string("JOINCODE"); }, 0);
  AssignmentRecord a;
  a.course_id = course;
  a.title = "t";
  a.spec = nlohmann::json::object();
  a.max_points = 1;
  const auto assignment = one->courses().create_assignment(a);
  constexpr int kJobs = 40;
  for (int i = 0; i < kJobs; ++i) one->courses().create_regrade_job(assignment, prof, i);
  std::mutex mutex;
  std::multiset<std::int64_t> claimed;
  std::map<std::string, int> by_server;
  std::vector<std::thread> runners;
  for (int t = 0; t < 4; ++t) {
    runners.emplace_back([&, t] {
      Store& s = t % 2 == 0 ? *one : *two;
      const std::string server = t % 2 == 0 ? "a" : "b";
      while (auto job = s.courses().claim_next_job(server)) {
        std::lock_guard lock(mutex);
        claimed.insert(job->id);
        ++by_server[server];
      }
    });
  }
  for (auto& r : runners) r.join();
  EXPECT_EQ(claimed.size(), static_cast<std::size_t>(kJobs));
  EXPECT_EQ(std::set<std::int64_t>(claimed.begin(), claimed.end()).size(), static_cast<std::size_t>(kJobs));  // none twice
  // Server a holds some for certain (the race above may have given it none on a slow machine).
  for (int i = 0; i < 5; ++i) one->courses().create_regrade_job(assignment, prof, 100 + i);
  while (one->courses().claim_next_job("a")) ++by_server["a"];
  // Server a dies holding its jobs: they are queued again when it is reaped, not before.
  EXPECT_EQ(two->courses().requeue_running_jobs(), 0);   // both servers are registered: nothing to take
  two->cluster().renew_lease("a", 100);
  const auto r = two->cluster().reap_server("a", "gone", 200);
  EXPECT_EQ(r.jobs_requeued, by_server["a"]);
  int again = 0;
  while (two->courses().claim_next_job("b")) ++again;
  EXPECT_EQ(again, r.jobs_requeued);
}

TEST_P(ClusterOn, OneServerHoldsAStationsLinkAtATime) {
  auto one = open(), two = open();
  one->cluster().register_server({"a", "http://127.0.0.1:1", "test", 0, 10'000});
  two->cluster().register_server({"b", "http://127.0.0.1:2", "test", 0, 10'000});
  const auto station = one->stations().create_station("room-101", "hash", 0);
  EXPECT_FALSE(one->cluster().claim_station_link(station, "a", 100));
  EXPECT_FALSE(one->cluster().claim_station_link(station, "a", 150));   // again: still a's
  EXPECT_EQ(two->cluster().claim_station_link(station, "b", 200), "a");   // refused while a's lease runs
  ASSERT_TRUE(two->cluster().station_link_holder("room-101", 200));
  EXPECT_EQ(two->cluster().station_link_holder("room-101", 200)->internal_url, "http://127.0.0.1:1");
  EXPECT_FALSE(two->cluster().station_link_holder("room-999", 200));
  two->cluster().release_station_link(station, "b");   // not b's: a keeps it
  EXPECT_EQ(two->cluster().claim_station_link(station, "b", 300), "a");
  one->cluster().release_station_link(station, "a");   // the link ended on a
  EXPECT_FALSE(one->cluster().station_link_holder("room-101", 300));
  EXPECT_FALSE(two->cluster().claim_station_link(station, "b", 400));
  // b dies (a lives on): its claim counts no more once its lease ran out.
  one->cluster().renew_lease("a", 20'000);
  EXPECT_FALSE(one->cluster().station_link_holder("room-101", 10'001));
  EXPECT_FALSE(one->cluster().claim_station_link(station, "a", 10'001));
  ASSERT_TRUE(one->cluster().station_link_holder("room-101", 10'002));
  EXPECT_EQ(one->cluster().station_link_holder("room-101", 10'002)->id, "a");
  // a dies in turn: reaping it removes its claim.
  one->cluster().renew_lease("a", 5'000);
  one->cluster().reap_server("a", "gone", 6'000);
  EXPECT_FALSE(two->cluster().station_link_holder("room-101", 6'000));
}

// A station rig's queue is one queue for every server (RigManager on StationStore::rig_queue):
// joined on one server, seen and changed on the other, taken out of service on either; many
// joins at once from both servers give each student one place; and the queue outlives the
// server that last changed it (a third server, started after the first is gone, has it).
TEST_P(ClusterOn, ARigsQueueIsOneQueueForEveryServerAndOutlivesThem) {
  auto one = open(), two = open();
  const auto station = one->stations().create_station("room-101", "hash", 0);
  one->stations().station_seen(
      station, R"({"type":"hello","protocol":1,"software":"test","rigs":[{"id":"cauca-1","preset":"cauca-lowcost"}]})", 0);
  ServerOptions o;
  o.database = ":memory:";
  ServerMetrics metrics;
  auto sessions_a = std::make_unique<SessionManager>(*one, o, metrics);
  SessionManager sessions_b(*two, o, metrics);
  auto a = std::make_unique<RigManager>(std::vector<maglev::rig::RigConfig>{}, *sessions_a, *one, o);
  RigManager b({}, sessions_b, *two, o);
  const std::string rig = "cauca-1@room-101";
  const User ana = *one->find_user(one->create_user("ana", Role::student, "h", 0));
  const User ben = *one->find_user(one->create_user("ben", Role::student, "h", 0));
  const User ida = *one->find_user(one->create_user("ida", Role::instructor, "h", 0));

  EXPECT_EQ(a->join(ana, rig)["position"], 0);
  EXPECT_EQ(b.join(ben, rig)["position"], 1) << "ben queues behind ana, though on the other server";
  EXPECT_EQ(b.describe(ana, rig)["you_hold"], true);
  EXPECT_EQ(a->describe(ben, rig)["holder"], "another user");
  EXPECT_EQ(a->describe(ida, rig)["queue"], nlohmann::json::array({"ben"}));
  EXPECT_EQ(b.join(ana, rig)["position"], 0) << "joining again on the other server keeps the place";

  // The instructor ends ana's slot on a: ben holds it, on b too; he leaves on b: nobody holds it.
  a->end_slot(ida, rig);
  EXPECT_EQ(b.describe(ben, rig)["you_hold"], true);
  EXPECT_EQ(b.describe(ana, rig)["position"], -1);
  b.leave(ben, rig);
  EXPECT_TRUE(a->describe(ida, rig)["holder"].is_null());
  try {
    a->leave(ben, rig);
    ADD_FAILURE() << "left twice";
  } catch (const DomainError& e) {
    EXPECT_EQ(e.kind(), ErrorKind::conflict);
  }

  // Out of service on b: closed on a as well, until it is back.
  b.join(ana, rig);
  b.set_in_service(ida, rig, false);
  EXPECT_EQ(a->describe(ana, rig)["state"], "out_of_service");
  EXPECT_EQ(a->describe(ana, rig)["position"], -1) << "taking it out of service empties the queue";
  try {
    a->join(ben, rig);
    ADD_FAILURE() << "joined a rig out of service";
  } catch (const DomainError& e) {
    EXPECT_NE(std::string(e.what()).find("out of service"), std::string::npos) << e.what();
  }
  a->set_in_service(ida, rig, true);

  // Twelve students join at once, half on each server: one place each, 0 to 11.
  std::vector<User> students;
  for (int i = 0; i < 12; ++i) {
    const std::string name = "s" + std::to_string(i);
    students.push_back(*one->find_user(one->create_user(name, Role::student, "h", 0)));
  }
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&, t] {
      RigManager& m = t % 2 == 0 ? *a : b;
      for (int i = t; i < 12; i += 4) m.join(students[i], rig);
    });
  for (auto& t : threads) t.join();
  std::set<int> places;
  for (const auto& s : students) places.insert(a->describe(s, rig)["position"].get<int>());
  EXPECT_EQ(places.size(), 12u);
  EXPECT_EQ(*places.begin(), 0);
  EXPECT_EQ(*places.rbegin(), 11);
  EXPECT_EQ(b.describe(ida, rig)["queue_length"], 11);

  // Server a goes; a third one, started afterwards on its own connections, has the same queue.
  const std::string holder = b.describe(ida, rig)["holder"];
  a.reset();
  sessions_a.reset();
  auto three = open();
  SessionManager sessions_c(*three, o, metrics);
  RigManager c({}, sessions_c, *three, o);
  EXPECT_EQ(c.describe(ida, rig)["holder"], holder);
  EXPECT_EQ(c.describe(ida, rig)["queue_length"], 11);
  for (const auto& s : students) EXPECT_EQ(c.describe(s, rig)["position"], b.describe(s, rig)["position"]);
}

INSTANTIATE_TEST_SUITE_P(Engines, ClusterOn, ::testing::Values(lab_test::Engine::sqlite, lab_test::Engine::postgresql),
                         lab_test::engine_name);

TEST(ClusterAddress, InternalUrlsAndServerIds) {
  ASSERT_TRUE(parse_internal_url("http://lab-1:8080"));
  EXPECT_EQ(parse_internal_url("http://lab-1:8080")->host, "lab-1");
  EXPECT_EQ(parse_internal_url("http://10.0.0.5:9000/")->port, 9000);
  EXPECT_FALSE(parse_internal_url("https://lab-1:8080"));
  EXPECT_FALSE(parse_internal_url("http://lab-1"));
  EXPECT_FALSE(parse_internal_url("http://lab-1:0"));
  EXPECT_FALSE(parse_internal_url("http://lab 1:80"));
  EXPECT_FALSE(parse_internal_url("http://lab-1:80/path"));
  EXPECT_EQ(check_server_id("lab-1.a_b"), "");
  EXPECT_NE(check_server_id(""), "");
  EXPECT_NE(check_server_id("a/b"), "");
  EXPECT_NE(check_server_id(std::string(65, 'a')), "");
  EXPECT_EQ(check_server_id(generate_server_id()), "");
  EXPECT_NE(generate_server_id(), generate_server_id());
}

}  // namespace
