// Sessions on rig stations (docs/rig-station.md, issue 18 items 2, 3, 5 and 7), on one machine
// over loopback: the lab server, real `maglev-lab rig-station` processes each with an
// in-process maglev-rig-emulator on a pty, and a bounded TCP relay (written here) between a
// station and the server that adds latency and can cut the link. The loop runs on the station;
// the server streams its samples, stores every one of them, and after a cut or a server SIGKILL
// the station's spool completes the stored run with the station's outcome and reason.
#include "lab_client.h"
#include "server_process.h"
#include "station_process.h"

#include "maglev/rig/emulator.h"
#include "maglev/server/auth.h"
#include "maglev/server/station_store.h"

#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sqlite3.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>

#include <atomic>
#include <csignal>
#include <deque>
#include <fstream>
#include <list>
#include <mutex>

using namespace lab_test;
using maglev::server::Role;
using clock_type = std::chrono::steady_clock;

namespace {

double seconds_since(clock_type::time_point t) { return std::chrono::duration<double>(clock_type::now() - t).count(); }

// ------------------------------------------------------------------ a bounded TCP relay
// Listens on a loopback port and joins each connection to the target port, holding every byte
// `delay_ms` in each direction (at most kMaxHeld bytes per direction: past it, it stops reading,
// so TCP's own flow control pushes back). cut() closes every connection and turns new ones away
// (accepted and closed at once) until restore().
class Relay {
 public:
  static constexpr std::size_t kMaxHeld = 4 << 20;

  Relay(unsigned short target, double delay_ms) : target_(target), delay_(std::chrono::microseconds(static_cast<long>(delay_ms * 1000))) {
    listen_ = socket(AF_INET, SOCK_STREAM, 0);
    int one = 1;
    setsockopt(listen_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = 0;
    if (bind(listen_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 || listen(listen_, 16) != 0) throw std::runtime_error("relay: bind");
    socklen_t len = sizeof a;
    getsockname(listen_, reinterpret_cast<sockaddr*>(&a), &len);
    port_ = ntohs(a.sin_port);
    acceptor_ = std::thread([this] { accept_loop(); });
  }
  ~Relay() {
    stop_ = true;
    shutdown(listen_, SHUT_RDWR);
    close(listen_);
    acceptor_.join();
    std::lock_guard lock(mutex_);
    for (auto& t : pumps_) t.join();
  }
  unsigned short port() const { return port_; }
  void set_target(unsigned short port) { target_ = port; }
  void cut() {
    cut_ = true;
    ++generation_;
  }
  void restore() { cut_ = false; }
  std::atomic<long> connections{0};

 private:
  void accept_loop() {
    while (!stop_) {
      pollfd p{listen_, POLLIN, 0};
      if (poll(&p, 1, 50) <= 0) continue;
      const int in = accept(listen_, nullptr, nullptr);
      if (in < 0) continue;
      if (cut_) {
        close(in);
        continue;
      }
      const int out = socket(AF_INET, SOCK_STREAM, 0);
      sockaddr_in a{};
      a.sin_family = AF_INET;
      a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
      a.sin_port = htons(target_.load());
      if (connect(out, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
        close(in);
        close(out);
        continue;
      }
      int one = 1;
      setsockopt(in, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
      setsockopt(out, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
      ++connections;
      auto closed = std::make_shared<std::atomic<int>>(0);
      std::lock_guard lock(mutex_);
      const long gen = generation_;
      pumps_.emplace_back([this, in, out, gen, closed] { pump(in, out, gen, closed); });
      pumps_.emplace_back([this, in, out, gen, closed] { pump(out, in, gen, closed); });
    }
  }
  // from → to, each chunk held delay_ms. Either side closing (or a cut) ends both directions.
  void pump(int from, int to, long gen, std::shared_ptr<std::atomic<int>> closed) {
    std::deque<std::pair<clock_type::time_point, std::string>> held;
    std::size_t held_bytes = 0;
    char buf[65536];
    bool eof = false;
    while (!stop_ && generation_ == gen && closed->load() == 0) {
      int wait_ms = 20;
      if (!held.empty()) {
        const auto due = held.front().first - clock_type::now();
        wait_ms = std::clamp(static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(due).count()), 0, 20);
      }
      pollfd p{from, static_cast<short>(eof || held_bytes >= kMaxHeld ? 0 : POLLIN), 0};
      poll(&p, 1, wait_ms);
      if (p.revents & (POLLIN | POLLHUP | POLLERR)) {
        const ssize_t n = read(from, buf, sizeof buf);
        if (n <= 0) eof = true;
        else {
          held.emplace_back(clock_type::now() + delay_, std::string(buf, static_cast<std::size_t>(n)));
          held_bytes += static_cast<std::size_t>(n);
        }
      }
      while (!held.empty() && held.front().first <= clock_type::now()) {
        const std::string& d = held.front().second;
        if (send(to, d.data(), d.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(d.size())) eof = true;
        held_bytes -= d.size();
        held.pop_front();
      }
      if (eof && held.empty()) break;
    }
    // the first of the two pumps to end closes both sockets
    if (closed->fetch_add(1) == 0) {
      shutdown(from, SHUT_RDWR);
      shutdown(to, SHUT_RDWR);
    } else {
      close(from);
      close(to);
    }
  }

  std::atomic<unsigned short> target_;
  std::chrono::microseconds delay_;
  int listen_ = -1;
  unsigned short port_ = 0;
  std::atomic<bool> stop_{false}, cut_{false};
  std::atomic<long> generation_{0};
  std::thread acceptor_;
  std::mutex mutex_;
  std::list<std::thread> pumps_;
};

json wait_run_ended(HttpClient& c, std::int64_t run_id, double timeout_s) {
  const auto t0 = clock_type::now();
  json run;
  while (seconds_since(t0) < timeout_s) {
    run = c.get("/api/runs/" + std::to_string(run_id)).js();
    if (run.contains("outcome") && run["outcome"] != "running") return run;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ADD_FAILURE() << "run " << run_id << " never ended: " << run.dump();
  return run;
}

json start_session(HttpClient& c, const std::string& rig, double duration_s) {
  auto q = c.post("/api/rigs/" + rig + "/queue", json::object());
  EXPECT_EQ(q.status, 200) << q.body;
  auto r = c.post("/api/sessions", json{{"experiment", example_document("cauca_pd_table4.json", duration_s)}, {"rig", rig}, {"start", true}});
  EXPECT_EQ(r.status, 201) << r.body;
  return r.js();
}

// The messages a station's spool still holds (-1: unreadable).
long spool_rows(const std::string& path) {
  sqlite3* db = nullptr;
  long n = -1;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db, "SELECT count(*) FROM outbox", -1, &st, nullptr) == SQLITE_OK && sqlite3_step(st) == SQLITE_ROW)
      n = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
  }
  sqlite3_close(db);
  return n;
}

std::string temp_dir() {
  char tmpl[] = "/tmp/maglev-station-test-XXXXXX";
  return mkdtemp(tmpl);
}

struct StationLab {
  RunningServer s;
  HttpClient admin{s.port()};
  HttpClient ana{s.port()}, ben{s.port()};
  std::string dir = temp_dir();
  StationLab() {
    s.add_user("root", Role::admin, "admin-password-1");
    s.add_user("ana", Role::student, "pw-ana-123");
    s.add_user("ben", Role::student, "pw-ben-123");
    EXPECT_EQ(admin.login("root", "admin-password-1").status, 200);
    EXPECT_EQ(ana.login("ana", "pw-ana-123").status, 200);
    EXPECT_EQ(ben.login("ben", "pw-ben-123").status, 200);
  }
  ~StationLab() {
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
  std::string add_station(const std::string& name) {
    const std::string token = "mls_" + maglev::server::new_token();
    s.server().store().stations().create_station(name, maglev::server::token_hash(token), 0);
    return token;
  }
  std::string url(unsigned short port) const { return "ws://127.0.0.1:" + std::to_string(port); }
};

// One station through a relay, its rig on an emulator, and a 30 s session on it with a viewer
// that reads until the session ends for it.
struct RelayedRun {
  maglev::rig::Emulator emu{emulator_options("cauca-1")};
  std::unique_ptr<Relay> relay;
  std::unique_ptr<StationProcess> st;
  json s;
  std::unique_ptr<Viewer> v;
  std::thread reader;
  RelayedRun(StationLab& lab, double relay_delay_ms, double grace_s) {
    emu.start();
    relay = std::make_unique<Relay>(lab.s.port(), relay_delay_ms);
    st = std::make_unique<StationProcess>(lab.dir, "room-1", lab.url(relay->port()), lab.add_station("room-1"), "cauca-1",
                                          emu.pty_path(), grace_s);
    if (wait_rig(lab.ana, "cauca-1@room-1", "online").is_null()) return;
    s = start_session(lab.ana, "cauca-1@room-1", 30.0);
    if (!s.contains("id")) return;
    v = std::make_unique<Viewer>(lab.s.port(), s["id"], lab.ana.cookie);
    reader = std::thread([this] { v->read_all(60); });
  }
  ~RelayedRun() {
    if (reader.joinable()) {
      relay->cut();
      reader.join();
    }
  }
  bool ok() const { return s.contains("run_id") && v; }
};

}  // namespace

// Two stations, each with its rig on an emulator, one of them through a relay with 100 ms each
// way: sessions on both run at once; viewers at the server get every sample; each stored run is
// complete, as long as the emulator's run, with the station's metrics; the rigs are listed as
// rig@station with their station; a station that goes away shows its rig offline with why.
TEST(StationSession, TwoStationsRunSessionsAtOnceEverySampleStreamedAndStored) {
  StationLab lab;
  maglev::rig::Emulator emu1(emulator_options("cauca-1")), emu2(emulator_options("cauca-2"));
  emu1.start();
  emu2.start();
  Relay relay(lab.s.port(), 100.0);
  StationProcess st1(lab.dir, "room-1", lab.url(lab.s.port()), lab.add_station("room-1"), "cauca-1", emu1.pty_path());
  StationProcess st2(lab.dir, "room-2", lab.url(relay.port()), lab.add_station("room-2"), "cauca-2", emu2.pty_path());
  const json r1 = wait_rig(lab.ana, "cauca-1@room-1", "online");
  const json r2 = wait_rig(lab.ana, "cauca-2@room-2", "online");
  ASSERT_FALSE(r1.is_null()) << st1.log_text();
  ASSERT_FALSE(r2.is_null()) << st2.log_text();
  EXPECT_EQ(r1["station"], "room-1");
  EXPECT_NEAR(r2["sample_time_s"].get<double>(), 0.001, 1e-9) << r2.dump();

  const json s1 = start_session(lab.ana, "cauca-1@room-1", 3.0);
  const json s2 = start_session(lab.ben, "cauca-2@room-2", 3.0);
  ASSERT_TRUE(s1.contains("id") && s2.contains("id"));
  EXPECT_EQ(s1["rig"], "cauca-1@room-1");
  Viewer v1(lab.s.port(), s1["id"], lab.ana.cookie), v2(lab.s.port(), s2["id"], lab.ben.cookie);
  std::thread t1([&] { v1.read_all(30); }), t2([&] { v2.read_all(30); });
  t1.join();
  t2.join();
  const long planned = 3000;   // 3 s at 1 kHz
  for (auto* pair : {&s1, &s2}) {
    const json run = wait_run_ended(*pair == s1 ? lab.ana : lab.ben, (*pair)["run_id"], 20);
    EXPECT_EQ(run["outcome"], "completed") << run.dump() << st1.log_text() << st2.log_text();
    EXPECT_EQ(run["samples_done"], planned);
    EXPECT_TRUE(run["metrics"].is_object() && run["metrics"].contains("rig_samples_received")) << run["metrics"].dump();
    const json trace = (*pair == s1 ? lab.ana : lab.ben).get("/api/runs/" + std::to_string((*pair)["run_id"].get<long>()) + "/trace.json").js();
    EXPECT_EQ(trace["rows"], planned);
  }
  // every sample reached the viewers, in order, without a gap
  for (Viewer* v : {&v1, &v2}) {
    std::uint64_t next = 0;
    for (const auto& [first, rows] : v->frames) {
      EXPECT_EQ(first, next);
      next = first + rows;
    }
    EXPECT_EQ(next, static_cast<std::uint64_t>(planned));
    bool stopped = false;
    for (const auto& e : v->events) stopped = stopped || (e["event"] == "stopped" && e["outcome"] == "completed");
    EXPECT_TRUE(stopped);
  }
  // the emulators sampled exactly the stored runs (their sample `planned` answers no command)
  EXPECT_EQ(emu1.stats().commands_received, planned) << emu1.status_line();
  EXPECT_EQ(emu2.stats().commands_received, planned) << emu2.status_line();
  // the station goes away: its rig shows offline, with why, and takes no session
  st1.kill_hard();
  const json gone = wait_rig(lab.ana, "cauca-1@room-1", "offline");
  EXPECT_NE(gone.value("reason", "").find("room-1"), std::string::npos) << gone.dump();
  auto refused = lab.ana.post("/api/sessions", json{{"experiment", example_document("cauca_pd_table4.json", 1.0)}, {"rig", "cauca-1@room-1"}, {"start", true}});
  EXPECT_EQ(refused.status, 409) << refused.body;
}

// The link through the relay (100 ms each way) is cut mid-run: the station keeps the loop for
// the grace period (2 s), then stops the run and makes the rig safe (its output is zero within
// the grace period plus a sample, allowing for a loaded machine's stalls); when the link comes
// back the station uploads its spool and the stored run is complete, as the emulator ran it,
// with the station's outcome and reason.
TEST(StationSession, ALinkCutMidRunEndsItSafeAfterTheGraceAndTheSpoolCompletesTheRun) {
  StationLab lab;
  RelayedRun t(lab, 100.0, 2.0);
  ASSERT_TRUE(t.ok()) << t.s.dump() << t.st->log_text();
  auto& emu = t.emu;
  auto& relay = *t.relay;
  auto& st = *t.st;
  const json& s = t.s;
  // a second of the run, then a change of the setpoint that the station applies and reports
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  auto c = lab.ana.post("/api/sessions/" + s["id"].get<std::string>() + "/changes",
                        json{{"reference", {{"type", "constant"}, {"value_m", 0.0055}}}});
  ASSERT_EQ(c.status, 200) << c.body << st.log_text();
  EXPECT_EQ(c.js()["pending"], true);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  ASSERT_TRUE(emu.sampling());
  const auto cut_at = clock_type::now();
  relay.cut();
  // the viewers are told: the session has ended here (the station's end comes with its upload)
  t.reader.join();
  // the rig's output: still driven during the grace, zero once it is over
  double zero_after = -1;
  while (seconds_since(cut_at) < 6.0) {
    if (!emu.sampling() && emu.output() == 0.0) {
      zero_after = seconds_since(cut_at);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  std::printf("link cut: the rig's output is zero %.3f s later (grace 2 s)\n", zero_after);
  ASSERT_GT(zero_after, 0) << "the rig was not made safe: " << emu.status_line() << "\n" << st.log_text();
  EXPECT_GE(zero_after, 2.0 - 0.05) << "the station kept the loop for the grace period";
  EXPECT_LE(zero_after, 2.0 + 0.001 + 0.3) << "grace + one sample, plus a loaded machine's stalls";
  const auto faults = emu.faults();
  EXPECT_NE(std::find(faults.begin(), faults.end(), RIG_FAULT_SAFE_REQUESTED), faults.end()) << "the station sent SAFE";
  // while the link is down the run is not ended in the store; the spool holds the rest
  EXPECT_EQ(lab.ana.get("/api/runs/" + std::to_string(s["run_id"].get<long>())).js()["outcome"], "running");
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  relay.restore();
  const json run = wait_run_ended(lab.ana, s["run_id"], 60);
  EXPECT_EQ(run["outcome"], "stopped") << run.dump() << st.log_text();
  EXPECT_NE(run.value("reason", "").find("link to the lab server was down"), std::string::npos) << run.dump();
  const long samples = run["samples_done"];
  EXPECT_EQ(samples, emu.stats().commands_received) << "every sample the rig took is stored: " << emu.status_line();
  EXPECT_GT(samples, 4000);   // 1 + 1.5 + 2 s of grace at 1 kHz, less the start
  const json detail = lab.ana.get("/api/runs/" + std::to_string(s["run_id"].get<long>())).js();
  ASSERT_EQ(detail["changes"].size(), 1u) << detail.dump();
  const json trace = lab.ana.get("/api/runs/" + std::to_string(s["run_id"].get<long>()) + "/trace.json").js();
  EXPECT_EQ(trace["rows"], samples);
  const long k = detail["changes"][0]["sample"];
  EXPECT_EQ(trace["data"]["reference_m"][static_cast<std::size_t>(k)], 0.0055) << "the change is in effect from its sample";
  EXPECT_NE(trace["data"]["reference_m"][static_cast<std::size_t>(k - 1)], 0.0055);
  // the spool is empty once the server acknowledged it
  // (the station holds its spool's lock while it runs: read it once the station is gone; the
  // last acknowledgement follows the run's end by a relay delay)
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  st.kill_hard();
  EXPECT_EQ(spool_rows(st.spool), 0) << "the station's spool still holds messages the server stored";
  EXPECT_GE(relay.connections.load(), 2);
}

// The lab server is killed (SIGKILL) mid-run: the station ends the run safe after its grace and
// keeps the spool; the restarted server does not mark the station's run aborted, and once the
// station is back (its backoff) the stored run is complete with the station's outcome.
TEST(StationSession, AStationWithASpoolCompletesItsRunAfterTheServerIsKilledAndRestarted) {
  const std::string dir = temp_dir();
  const std::string db = dir + "/lab.sqlite";
  int status = 0;
  const std::string out = run_command(std::string(MAGLEV_LAB_BIN) + " stations add room-1 --database " + db + " --migrations " +
                                          migrations_dir(), &status);
  ASSERT_EQ(status, 0) << out;
  const std::string token = out.substr(out.rfind("mls_"), out.find_last_not_of("\r\n") - out.rfind("mls_") + 1);
  maglev::rig::Emulator emu(emulator_options("cauca-1"));
  emu.start();
  std::int64_t run_id = 0;
  std::map<std::string, std::string> passwords;
  auto first = std::make_unique<ServerProcess>(db, dir + "/web");
  ASSERT_NE(first->port, 0);
  const std::regex demo("demo (instructor|student): user '([a-z]+)', password '([A-Za-z0-9]+)'");
  for (const auto& l : first->lines) {
    std::smatch m;
    if (std::regex_search(l, m, demo)) passwords[m[2]] = m[3];
  }
  Relay relay(first->port, 0.0);   // a fixed address for the station; the restarted server has another port
  StationProcess st(dir, "room-1", "ws://127.0.0.1:" + std::to_string(relay.port()), token, "cauca-1", emu.pty_path());
  {
    HttpClient c(first->port);
    ASSERT_EQ(c.login("student", passwords["student"]).status, 200);
    ASSERT_FALSE(wait_rig(c, "cauca-1@room-1", "online").is_null()) << st.log_text();
    const json s = start_session(c, "cauca-1@room-1", 20.0);
    run_id = s["run_id"];
    Viewer v(first->port, s["id"], c.cookie);
    std::thread reader([&] { v.read_all(60.0); });   // until the server dies
    std::this_thread::sleep_for(std::chrono::milliseconds(3000));
    EXPECT_TRUE(emu.sampling()) << emu.status_line();
    first->kill_hard();
    reader.join();
  }
  first.reset();
  // the station stops the run after its grace: the rig goes safe with nobody at the server
  const auto killed_at = clock_type::now();
  while (emu.sampling() && seconds_since(killed_at) < 8) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  EXPECT_FALSE(emu.sampling()) << st.log_text();
  const long rig_samples = emu.stats().commands_received;
  ServerProcess second(db, dir + "/web");
  ASSERT_NE(second.port, 0);
  relay.set_target(second.port);
  HttpClient c(second.port);
  ASSERT_EQ(c.login("student", passwords["student"]).status, 200);
  const json before = c.get("/api/runs/" + std::to_string(run_id)).js();
  EXPECT_NE(before["outcome"], "aborted") << "a station's run is left for its station: " << before.dump();
  const json run = wait_run_ended(c, run_id, 60);
  EXPECT_EQ(run["outcome"], "stopped") << run.dump() << st.log_text();
  EXPECT_NE(run.value("reason", "").find("link to the lab server was down"), std::string::npos) << run.dump();
  EXPECT_EQ(run["samples_done"], rig_samples) << emu.status_line();
  const json trace = c.get("/api/runs/" + std::to_string(run_id) + "/trace.json").js();
  EXPECT_EQ(trace["rows"], rig_samples);
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

// The stopped event of a station's run follows its stored end, as a simulated run's does: with
// the database held by another writer for a second as the run ends, the viewers' stream stays
// open until the end is stored, and a page that fetches the run on `stopped` finds it completed
// with its metrics (before, the event went out as the station reported the end).
TEST(StationSession, TheStoppedEventFollowsTheStoredEnd) {
  StationLab lab;
  maglev::rig::Emulator emu(emulator_options("cauca-1"));
  emu.start();
  StationProcess st(lab.dir, "room-1", lab.url(lab.s.port()), lab.add_station("room-1"), "cauca-1", emu.pty_path());
  ASSERT_FALSE(wait_rig(lab.ana, "cauca-1@room-1", "online").is_null()) << st.log_text();
  const json s = start_session(lab.ana, "cauca-1@room-1", 2.0);
  ASSERT_TRUE(s.contains("id")) << s.dump();
  Viewer v(lab.s.port(), s["id"], lab.ana.cookie);
  std::thread reader([&] { v.read_all(30); });
  // from 1.5 s (before the end at 2 s) to 3 s: the lab's store waits for this writer
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(lab.s.options.database.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr), SQLITE_OK) << sqlite3_errmsg(db);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr);
  sqlite3_close(db);
  reader.join();
  ASSERT_FALSE(v.events.empty());
  EXPECT_EQ(v.events.back()["event"], "stopped") << v.events.back().dump();
  const json now = lab.ana.get("/api/runs/" + std::to_string(s["run_id"].get<long>())).js();
  EXPECT_EQ(now["outcome"], "completed") << now.dump() << st.log_text();
  EXPECT_TRUE(now["metrics"].is_object()) << now.dump();
}

// A short cut (shorter than the grace period): the station reconnects while its run still goes,
// but the server has ended the live session for its viewers, so nobody could watch or stop the
// run: the server tells the station to stop it, and the stored run says so.
TEST(StationSession, ALinkBackWithinTheGraceFindsNoSessionAndTheRunIsStopped) {
  StationLab lab;
  RelayedRun t(lab, 0.0, 5.0);
  ASSERT_TRUE(t.ok()) << t.s.dump() << t.st->log_text();
  auto& emu = t.emu;
  auto& relay = *t.relay;
  auto& st = *t.st;
  const json& s = t.s;
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  relay.cut();
  t.reader.join();   // the session ends for its viewers at once
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  relay.restore();   // back within the station's grace (5 s here): it reconnects after 1 s
  const json run = wait_run_ended(lab.ana, s["run_id"], 30);
  EXPECT_EQ(run["outcome"], "stopped") << run.dump() << st.log_text();
  EXPECT_NE(run.value("reason", "").find("no live session"), std::string::npos) << run.dump();
  EXPECT_LT(run["samples_done"].get<long>(), 5000) << "stopped when the link came back, not at the grace's end";
  EXPECT_EQ(run["samples_done"], emu.stats().commands_received);
  for (int i = 0; i < 200 && emu.sampling(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_FALSE(emu.sampling()) << "the rig is safe";
}

// A quiet link lives: a station with nothing to report stays linked past the 20 s idle
// timeout of both ends, kept up by the server's pings (Beast without keep_alive_pings ended
// every link 20 s after its handshake, whatever it read meanwhile).
TEST(StationSession, AQuietLinkStaysUpPastTheIdleTimeout) {
  StationLab lab;
  maglev::rig::Emulator emu{emulator_options("cauca-1")};
  emu.start();
  StationProcess st(lab.dir, "room-1", lab.url(lab.s.port()), lab.add_station("room-1"), "cauca-1", emu.pty_path());
  ASSERT_FALSE(wait_rig(lab.ana, "cauca-1@room-1", "online").is_null()) << st.log_text();
  std::this_thread::sleep_for(std::chrono::seconds(26));
  const std::string log = st.log_text();
  EXPECT_EQ(log.find("link was lost"), std::string::npos) << log;
  EXPECT_EQ(wait_rig(lab.ana, "cauca-1@room-1", "online", 1.0)["state"], "online");
}
