// Sessions on a physical rig, end to end over maglev-rig-emulator's pseudo-terminal: the rig
// file, the handshake, a PD run stored with its trace and close to the twin's, the faults (the
// emulator killed or silent, garbage on the line, the server killed, the browser gone), the
// queue and the instructors' actions, gating, and an absent rig that stays offline.
#include "lab_client.h"
#include "server_process.h"

#include "maglev/rig/emulator.h"
#include "maglev/sim/batch.h"

#include <gtest/gtest.h>

#include <cmath>
#include <optional>
#include <csignal>
#include <fstream>
#include <sys/wait.h>

using namespace lab_test;
using maglev::server::Role;
using clock_type = std::chrono::steady_clock;

namespace {

std::int64_t unix_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

json cauca_document(double duration_s) { return example_document("cauca_pd_table4.json", duration_s); }

// An in-process emulator as cauca-1. Its watchdog is 1 s unless a test is about the watchdog
// (see RigLab::tolerant for why).
maglev::rig::EmulatorOptions emulator_options(std::optional<json> document = std::nullopt, int watchdog_ms = 1000) {
  maglev::rig::EmulatorOptions eo;
  eo.preset = "cauca-lowcost";
  eo.rig_id = "cauca-1";
  eo.document = std::move(document);
  eo.watchdog_ms = watchdog_ms;
  return eo;
}

// maglev-rig-emulator as a child process (so that it can be killed like a real rig unplugged).
class EmulatorProcess {
 public:
  explicit EmulatorProcess(const std::vector<std::string>& args) {
    int fds[2];
    if (pipe(fds) != 0) throw std::runtime_error("pipe");
    pid_ = fork();
    if (pid_ == 0) {
      dup2(fds[1], 1);
      close(fds[0]);
      close(fds[1]);
      std::vector<char*> argv{const_cast<char*>(MAGLEV_RIG_EMULATOR_BIN)};
      for (auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(MAGLEV_RIG_EMULATOR_BIN, argv.data());
      _exit(127);
    }
    close(fds[1]);
    FILE* out = fdopen(fds[0], "r");
    char line[512];
    while (std::fgets(line, sizeof line, out)) {
      std::string l(line);
      if (l.rfind("pty: ", 0) == 0) {
        pty = l.substr(5, l.find_last_not_of("\r\n") - 4);
        break;
      }
    }
    out_ = out;
  }
  ~EmulatorProcess() {
    kill_hard();
    if (out_) std::fclose(out_);
  }
  void kill_hard() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
      pid_ = -1;
    }
  }
  std::string pty;

 private:
  pid_t pid_ = -1;
  FILE* out_ = nullptr;
};

// The emulator zeroes its output and stops sampling first, then reports the fault: wait (at
// most 1 s) for the report.
std::vector<std::uint8_t> faults_reported(const maglev::rig::Emulator& emu) {
  for (int i = 0; i < 200 && emu.faults().empty(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  return emu.faults();
}

std::string write_rig_file(const std::string& dir, const std::string& device, json extra = json::object()) {
  json rig = {{"id", "cauca-1"}, {"device", device}, {"baud", 115200}, {"preset", "cauca-lowcost"},
              {"description", "test bench"}};
  rig.update(extra);
  const std::string path = dir + "/rigs.json";
  std::ofstream(path) << json{{"rigs", {rig}}}.dump();
  return path;
}

// A server whose rig file points at `device`.
struct RigLab {
  // The server's missing-sample timeout is raised to 200 sample periods here: on a loaded VM
  // the kernel's pty buffer work is delayed by up to ~20 ms now and then (docs/rig.md), which
  // would fault runs whose point is not the timeout. The timing tests set their own.
  static maglev::server::ServerOptions tolerant() {
    maglev::server::ServerOptions o;
    o.rig_sample_timeout_periods = 200;
    return o;
  }
  explicit RigLab(const std::string& device, json rig_extra = json::object(),
                  maglev::server::ServerOptions o = tolerant()) {
    char tmpl[] = "/tmp/maglev-rig-test-XXXXXX";
    dir = mkdtemp(tmpl);
    o.rigs = write_rig_file(dir, device, std::move(rig_extra));
    server = std::make_unique<RunningServer>(o);
    server->add_user("ana", Role::student, "pw-ana-123");
    server->add_user("ben", Role::student, "pw-ben-123");
    server->add_user("cai", Role::student, "pw-cai-123");
    server->add_user("prof", Role::instructor, "pw-prof-123");
  }
  ~RigLab() {
    server.reset();
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
  HttpClient login(const std::string& user) {
    HttpClient c(server->port());
    auto r = c.request(http::verb::post, "/api/login", json{{"username", user}, {"password", "pw-" + user + "-123"}}.dump());
    EXPECT_EQ(r.status, 200) << r.body;
    c.cookie = r.cookie("maglev_session");
    return c;
  }
  // Waits until GET /api/rigs shows the rig in `state`; returns the rig's JSON.
  json wait_state(HttpClient& c, const std::string& state, double timeout_s = 10.0) {
    const auto end = clock_type::now() + std::chrono::milliseconds(static_cast<long>(timeout_s * 1000));
    json rig;
    while (clock_type::now() < end) {
      rig = c.request(http::verb::get, "/api/rigs/cauca-1").js();
      if (rig.value("state", "") == state) return rig;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ADD_FAILURE() << "rig never became " << state << ": " << rig.dump();
    return rig;
  }
  json run_summary(HttpClient& c, std::int64_t run_id, double timeout_s = 10.0) {
    const auto end = clock_type::now() + std::chrono::milliseconds(static_cast<long>(timeout_s * 1000));
    json run;
    while (clock_type::now() < end) {
      run = c.request(http::verb::get, "/api/runs/" + std::to_string(run_id)).js();
      if (run.contains("outcome") && run["outcome"] != "running") return run;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ADD_FAILURE() << "run " << run_id << " never ended: " << run.dump();
    return run;
  }
  std::string dir;
  std::unique_ptr<RunningServer> server;
};

json create_rig_session(HttpClient& c, const json& doc, bool start, int expect = 201) {
  auto r = c.request(http::verb::post, "/api/sessions", json{{"experiment", doc}, {"rig", "cauca-1"}, {"start", start}}.dump());
  EXPECT_EQ(r.status, expect) << r.body;
  return r.js();
}

std::vector<double> column_of(const json& trace, const std::string& name) {
  if (!trace["data"].contains(name)) {
    ADD_FAILURE() << "no column " << name;
    return {};
  }
  std::vector<double> out;
  for (const auto& v : trace["data"][name]) out.push_back(v.is_number() ? v.get<double>() : NAN);
  return out;
}

}  // namespace

// The issue's end-to-end run: a 3 s PD run of seed 000 (Table 4) on the emulated rig from a
// server session, stored with its trace; the same document on the twin gives the same trace up
// to the float32 of the wire, as long as every command reaches the rig before its next tick.
TEST(RigSession, EmulatedPdRunIsStoredAndMatchesTheTwin) {
  const json doc = cauca_document(3.0);
  maglev::rig::Emulator emu(emulator_options(doc));
  emu.start();
  RigLab lab(emu.pty_path());
  auto ana = lab.login("ana");
  const json online = lab.wait_state(ana, "online");
  EXPECT_EQ(online["firmware"], "1.0.0") << online.dump();
  EXPECT_DOUBLE_EQ(online["sample_time_s"].get<double>(), 0.001);

  // No slot, no session.
  auto refused = create_rig_session(ana, doc, true, 409);
  EXPECT_NE(refused["error"].get<std::string>().find("do not hold its slot"), std::string::npos) << refused.dump();
  auto q = ana.request(http::verb::post, "/api/rigs/cauca-1/queue").js();
  EXPECT_EQ(q["position"], 0) << q.dump();
  EXPECT_EQ(q["you_hold"], true);

  json s = create_rig_session(ana, doc, false);
  ASSERT_TRUE(s.contains("id")) << s.dump();
  EXPECT_EQ(s["rig"], "cauca-1");
  Viewer v(lab.server->port(), s["id"], ana.cookie);
  ASSERT_FALSE(v.handshake_error()) << v.handshake_error().message();
  auto st = ana.request(http::verb::post, "/api/sessions/" + s["id"].get<std::string>() + "/start");
  EXPECT_EQ(st.status, 200) << st.body;
  EXPECT_EQ(ana.request(http::verb::post, "/api/sessions/" + s["id"].get<std::string>() + "/pause").status, 409)
      << "a rig session cannot pause";
  v.read_all(20.0);
  const json run = lab.run_summary(ana, s["run_id"]);
  ASSERT_EQ(run["outcome"], "completed") << run.dump() << "\n" << emu.status_line();
  EXPECT_EQ(run["rig"], "cauca-1");
  EXPECT_EQ(run["samples_done"], 3000);
  EXPECT_EQ(run["metrics"]["rig_samples_received"], 3001);
  EXPECT_EQ(run["metrics"]["rig_commands_clamped"], 0);
  const json trace = ana.request(http::verb::get, "/api/runs/" + std::to_string(s["run_id"].get<int>()) + "/trace.json").js();
  ASSERT_EQ(trace["rows"], 3000);

  // The twin: the same document in batch.
  const auto twin = maglev::sim::run_batch(doc);
  const auto rig_gap = column_of(trace, "gap_m");
  const auto rig_u = column_of(trace, "command");
  const auto twin_gap = twin.loop->trace().column("gap_m");
  const auto twin_u = twin.loop->trace().column("command");
  ASSERT_EQ(twin_gap.size(), rig_gap.size());
  double max_gap = 0, max_u = 0;
  for (size_t k = 0; k < rig_gap.size(); ++k) {
    max_gap = std::max(max_gap, std::abs(rig_gap[k] - twin_gap[k]));
    max_u = std::max(max_u, std::abs(rig_u[k] - twin_u[k]));
  }
  const auto stats = emu.stats();
  RecordProperty("max_gap_difference_m", std::to_string(max_gap));
  std::printf("emulated rig vs twin: max |gap difference| %.3g m, max |command difference| %.3g; stale ticks %ld\n",
              max_gap, max_u, stats.stale_ticks);
  // The wire carries the gap as float32 (relative 6e-8 of ~5 mm: 3e-10 m). With no stale
  // tick the runs are the same up to that rounding; a command that missed its tick (a loaded
  // machine) holds the previous one for a sample, which the loop corrects within a few samples.
  if (stats.stale_ticks == 0) {
    EXPECT_LT(max_gap, 1e-8);
  }
  EXPECT_LT(max_gap, 2e-4) << "the rig's run left the twin's";
}

TEST(RigSession, EmulatorKilledMidRunFaultsAndTheRunIsKept) {
  const json doc = cauca_document(5.0);
  auto emu = std::make_unique<EmulatorProcess>(
      std::vector<std::string>{"--preset", "cauca-lowcost", "--rig-id", "cauca-1"});
  ASSERT_FALSE(emu->pty.empty());
  RigLab lab(emu->pty);
  auto ana = lab.login("ana");
  lab.wait_state(ana, "online");
  ana.request(http::verb::post, "/api/rigs/cauca-1/queue");
  json s = create_rig_session(ana, doc, false);
  Viewer v(lab.server->port(), s["id"], ana.cookie);
  ana.request(http::verb::post, "/api/sessions/" + s["id"].get<std::string>() + "/start");
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  const auto killed_ms = unix_ms();
  emu->kill_hard();
  v.read_all(10.0);
  const json run = lab.run_summary(ana, s["run_id"]);
  EXPECT_EQ(run["outcome"], "fault") << run.dump();
  const std::string reason = run["reason"];
  EXPECT_TRUE(reason.find("disconnect") != std::string::npos || reason.find("no sample") != std::string::npos) << reason;
  const auto ended = run["ended_at_ms"].get<std::int64_t>();
  std::printf("emulator killed: session fault %lld ms later (%s)\n", static_cast<long long>(ended - killed_ms), reason.c_str());
  // The loss is seen at once (EOF on the pty): within the missing-sample timeout of 200 ms with
  // margin, whatever the machine's load (about a millisecond on a quiet one).
  EXPECT_LE(ended - killed_ms, 300) << "the session must fault as soon as the rig is lost";
  const std::int64_t done = run["samples_done"];
  EXPECT_GT(done, 500) << "the samples before the fault are kept";
  const json trace = ana.request(http::verb::get, "/api/runs/" + std::to_string(s["run_id"].get<int>()) + "/trace.json").js();
  EXPECT_EQ(trace["rows"], done);
  // The rig shows offline (its pty is gone), and the server goes on.
  const json rig = lab.wait_state(ana, "offline");
  EXPECT_FALSE(rig["reason"].get<std::string>().empty());
  EXPECT_EQ(ana.request(http::verb::get, "/healthz").status, 200);
}

TEST(RigSession, SilentRigFaultsTheSessionByTimeout) {
  const json doc = cauca_document(5.0);
  maglev::rig::EmulatorOptions eo;
  eo.preset = "cauca-lowcost";
  eo.rig_id = "cauca-1";
  eo.stop_answering_after_s = 2.0;   // the rig's clock starts at its construction: it goes quiet mid-run
  maglev::rig::Emulator emu(eo);
  emu.start();
  RigLab lab(emu.pty_path(), json::object(), maglev::server::ServerOptions{});   // the default timeout
  auto ana = lab.login("ana");
  lab.wait_state(ana, "online");
  ana.request(http::verb::post, "/api/rigs/cauca-1/queue");
  json s = create_rig_session(ana, doc, false);
  Viewer v(lab.server->port(), s["id"], ana.cookie);
  ana.request(http::verb::post, "/api/sessions/" + s["id"].get<std::string>() + "/start");
  v.read_all(10.0);
  const json run = lab.run_summary(ana, s["run_id"]);
  EXPECT_EQ(run["outcome"], "fault") << run.dump();
  EXPECT_NE(run["reason"].get<std::string>().find("no sample"), std::string::npos) << run.dump();
}

TEST(RigSession, GarbageOnTheLineIsCountedAndTheRunContinues) {
  const json doc = cauca_document(2.0);
  auto eo = emulator_options(doc);
  eo.garbage_every = 25;
  maglev::rig::Emulator emu(eo);
  emu.start();
  RigLab lab(emu.pty_path());
  auto ana = lab.login("ana");
  auto prof = lab.login("prof");
  lab.wait_state(ana, "online");
  ana.request(http::verb::post, "/api/rigs/cauca-1/queue");
  json s = create_rig_session(ana, doc, false);
  Viewer v(lab.server->port(), s["id"], ana.cookie);
  ana.request(http::verb::post, "/api/sessions/" + s["id"].get<std::string>() + "/start");
  v.read_all(20.0);
  const json run = lab.run_summary(ana, s["run_id"]);
  EXPECT_EQ(run["outcome"], "completed") << run.dump();
  EXPECT_EQ(run["samples_done"], 2000);
  const json rig = prof.request(http::verb::get, "/api/rigs/cauca-1").js();
  const auto& link = rig["link"];
  EXPECT_GT(link["bytes_discarded"].get<double>() + link["crc_errors"].get<double>() + link["framing_errors"].get<double>(), 0)
      << rig.dump();
  EXPECT_GE(emu.stats().garbage_bursts, 2000 / 25 - 2);
  EXPECT_FALSE(ana.request(http::verb::get, "/api/rigs/cauca-1").js().contains("link")) << "link counters are for instructors";
}

// The server killed mid-run: nothing sends commands any more, and the rig's own watchdog zeroes
// the output within its timeout (50 ms) and reports the fault.
TEST(RigSession, ServerKilledTheRigWatchdogZeroesTheOutput) {
  maglev::rig::EmulatorOptions eo;
  eo.preset = "cauca-lowcost";
  eo.rig_id = "cauca-1";
  eo.watchdog_ms = 50;
  maglev::rig::Emulator emu(eo);
  emu.start();
  char tmpl[] = "/tmp/maglev-rig-kill-XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  const std::string rigs = write_rig_file(dir, emu.pty_path());
  setenv("MAGLEV_RIGS", rigs.c_str(), 1);
  setenv("MAGLEV_RIG_SAMPLE_TIMEOUT_PERIODS", "200", 1);
  ServerProcess server(dir + "/lab.sqlite", dir + "/web");
  unsetenv("MAGLEV_RIGS");
  unsetenv("MAGLEV_RIG_SAMPLE_TIMEOUT_PERIODS");
  ASSERT_NE(server.port, 0);
  std::string password;
  for (const auto& l : server.lines)
    if (auto at = l.find("demo student: user 'student', password '"); at != std::string::npos)
      password = l.substr(at + 40, l.find('\'', at + 40) - at - 40);
  ASSERT_FALSE(password.empty());
  HttpClient c(server.port);
  auto r = c.request(http::verb::post, "/api/login", json{{"username", "student"}, {"password", password}}.dump());
  ASSERT_EQ(r.status, 200) << r.body;
  c.cookie = r.cookie("maglev_session");
  for (int i = 0; i < 200 && c.request(http::verb::get, "/api/rigs/cauca-1").js().value("state", "") != "online"; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  c.request(http::verb::post, "/api/rigs/cauca-1/queue");
  r = c.request(http::verb::post, "/api/sessions", json{{"experiment", cauca_document(10.0)}, {"rig", "cauca-1"}, {"start", true}}.dump());
  ASSERT_EQ(r.status, 201) << r.body;
  for (int i = 0; i < 200 && emu.stats().commands_received < 300; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_GE(emu.stats().commands_received, 300) << emu.status_line();
  ASSERT_TRUE(emu.sampling());
  const auto killed = clock_type::now();
  server.kill_hard();
  while (emu.sampling() && clock_type::now() - killed < std::chrono::seconds(2))
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  const double after_ms = std::chrono::duration<double, std::milli>(clock_type::now() - killed).count();
  std::printf("server killed: the rig's watchdog zeroed the output %.1f ms later\n", after_ms);
  EXPECT_FALSE(emu.sampling());
  EXPECT_EQ(emu.output(), 0.0);
  const auto faults = faults_reported(emu);
  ASSERT_FALSE(faults.empty());
  EXPECT_EQ(faults.back(), RIG_FAULT_WATCHDOG);
  EXPECT_LE(after_ms, 50.0 + 25.0) << "the watchdog's 50 ms, and a scheduling margin";
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

// The browser gone: the session on the rig stops after rig_viewer_timeout_s without a viewer,
// the rig is made safe and the slot goes to the next in line.
TEST(RigSession, ViewerGoneStopsTheSessionAndReleasesTheSlot) {
  maglev::rig::Emulator emu(emulator_options());
  emu.start();
  auto o = RigLab::tolerant();
  o.rig_viewer_timeout_s = 0.5;
  RigLab lab(emu.pty_path(), json::object(), o);
  auto ana = lab.login("ana");
  auto ben = lab.login("ben");
  lab.wait_state(ana, "online");
  ana.request(http::verb::post, "/api/rigs/cauca-1/queue");
  EXPECT_EQ(ben.request(http::verb::post, "/api/rigs/cauca-1/queue").js()["position"], 1);
  json s = create_rig_session(ana, cauca_document(20.0), false);
  {
    Viewer v(lab.server->port(), s["id"], ana.cookie);
    ana.request(http::verb::post, "/api/sessions/" + s["id"].get<std::string>() + "/start");
    std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  }   // the browser closes
  const json run = lab.run_summary(ana, s["run_id"], 10.0);
  EXPECT_EQ(run["outcome"], "stopped") << run.dump();
  EXPECT_NE(run["reason"].get<std::string>().find("no viewer"), std::string::npos) << run.dump();
  for (int i = 0; i < 100 && emu.sampling(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_FALSE(emu.sampling()) << "the rig was made safe";
  const auto faults = faults_reported(emu);
  ASSERT_FALSE(faults.empty());
  EXPECT_EQ(faults.back(), RIG_FAULT_SAFE_REQUESTED);
  const json rig = ben.request(http::verb::get, "/api/rigs/cauca-1").js();
  EXPECT_EQ(rig["position"], 0) << "the slot went to ben: " << rig.dump();
}

// Three users ask for one rig: they get it in order, each for at most their slot.
TEST(RigSession, QueueGrantsInOrderEachForAtMostTheSlot) {
  maglev::rig::Emulator emu(emulator_options());
  emu.start();
  RigLab lab(emu.pty_path(), json{{"slot_s", 1.0}});
  auto ana = lab.login("ana");
  auto ben = lab.login("ben");
  auto cai = lab.login("cai");
  auto prof = lab.login("prof");
  lab.wait_state(ana, "online");
  EXPECT_EQ(ana.request(http::verb::post, "/api/rigs/cauca-1/queue").js()["position"], 0);
  const json b = ben.request(http::verb::post, "/api/rigs/cauca-1/queue").js();
  const json c = cai.request(http::verb::post, "/api/rigs/cauca-1/queue").js();
  EXPECT_EQ(b["position"], 1);
  EXPECT_EQ(c["position"], 2);
  EXPECT_LE(b["estimated_wait_s"].get<double>(), 1.0);
  EXPECT_GT(c["estimated_wait_s"].get<double>(), 1.0);
  EXPECT_LE(c["estimated_wait_s"].get<double>(), 2.0);
  EXPECT_EQ(b["holder"], "another user") << "students do not see who holds it";
  const json staff = prof.request(http::verb::get, "/api/rigs/cauca-1").js();
  EXPECT_EQ(staff["holder"], "ana");
  EXPECT_EQ(staff["queue"], (json{"ben", "cai"}));
  // ana runs a long session: it is stopped when her slot is over.
  json s = create_rig_session(ana, cauca_document(20.0), true);
  Viewer v(lab.server->port(), s["id"], ana.cookie);
  std::vector<std::string> order;
  std::map<std::string, clock_type::time_point> granted;
  const auto t0 = clock_type::now();
  std::map<std::string, HttpClient*> who = {{"ana", &ana}, {"ben", &ben}, {"cai", &cai}};
  std::string last;
  while (clock_type::now() - t0 < std::chrono::seconds(8) && order.size() < 3) {
    const json r = prof.request(http::verb::get, "/api/rigs/cauca-1").js();
    const std::string h = r["holder"].is_string() ? r["holder"].get<std::string>() : "";
    if (h != last && !h.empty()) {
      order.push_back(h);
      granted[h] = clock_type::now();
    }
    last = h;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(order, (std::vector<std::string>{"ana", "ben", "cai"}));
  const json run = lab.run_summary(ana, s["run_id"]);
  EXPECT_EQ(run["outcome"], "stopped") << run.dump();
  EXPECT_NE(run["reason"].get<std::string>().find("slot"), std::string::npos) << run.dump();
  EXPECT_LT(run["samples_done"].get<double>(), 1500) << "at most her 1 s slot (and a poll)";
  if (granted.count("ben") && granted.count("cai")) {
    const double ben_held = std::chrono::duration<double>(granted["cai"] - granted["ben"]).count();
    EXPECT_LE(ben_held, 1.0 + 0.3) << "ben held it at most his slot";
  }
}

TEST(RigSession, InstructorsEndSlotsAndTakeTheRigOutOfService) {
  maglev::rig::Emulator emu(emulator_options());
  emu.start();
  RigLab lab(emu.pty_path());
  auto ana = lab.login("ana");
  auto ben = lab.login("ben");
  auto prof = lab.login("prof");
  lab.wait_state(ana, "online");
  ana.request(http::verb::post, "/api/rigs/cauca-1/queue");
  ben.request(http::verb::post, "/api/rigs/cauca-1/queue");
  EXPECT_EQ(ben.request(http::verb::post, "/api/rigs/cauca-1/end-slot").status, 403);
  EXPECT_EQ(ben.request(http::verb::post, "/api/rigs/cauca-1/service", R"({"in_service": false})").status, 403);
  json s = create_rig_session(ana, cauca_document(20.0), true);
  auto r = prof.request(http::verb::post, "/api/rigs/cauca-1/end-slot");
  EXPECT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(r.js()["holder"], "ben");
  const json run = lab.run_summary(ana, s["run_id"]);
  EXPECT_EQ(run["outcome"], "stopped");
  EXPECT_NE(run["reason"].get<std::string>().find("ended by prof"), std::string::npos) << run.dump();
  r = prof.request(http::verb::post, "/api/rigs/cauca-1/service", R"({"in_service": false})");
  EXPECT_EQ(r.status, 200) << r.body;
  EXPECT_EQ(r.js()["state"], "out_of_service");
  EXPECT_EQ(ben.request(http::verb::get, "/api/rigs/cauca-1").js()["position"], -1) << "the queue was emptied";
  r = ben.request(http::verb::post, "/api/rigs/cauca-1/queue");
  EXPECT_EQ(r.status, 409);
  EXPECT_NE(r.js()["error"].get<std::string>().find("out of service"), std::string::npos) << r.body;
  EXPECT_EQ(prof.request(http::verb::post, "/api/rigs/cauca-1/service", R"({"in_service": true})").js()["in_service"], true);
  lab.wait_state(ben, "online");
  EXPECT_EQ(prof.request(http::verb::post, "/api/rigs/cauca-1/service", R"({"in_service": "yes"})").status, 400);
  EXPECT_EQ(ben.request(http::verb::post, "/api/rigs/nope/queue").status, 404);
}

TEST(RigSession, GatingNeedsACleanTwinRunOfTheSameExperiment) {
  const json doc = cauca_document(0.5);
  maglev::rig::Emulator emu(emulator_options(doc));
  emu.start();
  RigLab lab(emu.pty_path(), json{{"gating", true}});
  auto ana = lab.login("ana");
  lab.wait_state(ana, "online");
  EXPECT_EQ(ana.request(http::verb::get, "/api/rigs/cauca-1").js()["gating"], true);
  ana.request(http::verb::post, "/api/rigs/cauca-1/queue");
  const json refused = create_rig_session(ana, doc, true, 403);
  EXPECT_NE(refused["error"].get<std::string>().find("simulated twin"), std::string::npos) << refused.dump();
  // The same experiment on the twin, to its end.
  auto r = ana.request(http::verb::post, "/api/sessions", json{{"experiment", doc}, {"start", true}}.dump());
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_EQ(lab.run_summary(ana, r.js()["run_id"])["outcome"], "completed");
  // Another experiment (other gains) is still refused; this one is granted.
  json other = doc;
  other["controller"] = {{"type", "pd"}, {"parameters", {{"Kp", -0.7}, {"Td_s", 0.079}, {"offset", 0.295}, {"error_unit", "cm"}}}};
  create_rig_session(ana, other, true, 403);
  const json s = create_rig_session(ana, doc, false);
  EXPECT_TRUE(s.contains("id")) << s.dump();
}

TEST(RigSession, AnAbsentRigIsOfflineAndTheServerRuns) {
  RigLab lab("/dev/maglev-no-such-device");
  auto ana = lab.login("ana");
  const json rig = lab.wait_state(ana, "offline");
  EXPECT_NE(rig["reason"].get<std::string>().find("/dev/maglev-no-such-device"), std::string::npos) << rig.dump();
  ana.request(http::verb::post, "/api/rigs/cauca-1/queue");
  const json refused = create_rig_session(ana, cauca_document(1.0), true, 409);
  EXPECT_NE(refused["error"].get<std::string>().find("offline"), std::string::npos) << refused.dump();
  // The simulated twin works as ever.
  auto r = ana.request(http::verb::post, "/api/sessions", json{{"experiment", cauca_document(0.2)}, {"start", true}}.dump());
  EXPECT_EQ(r.status, 201) << r.body;
}

TEST(RigSession, ABadRigFileStopsTheServerWithTheFieldNamed) {
  char tmpl[] = "/tmp/maglev-rig-bad-XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  std::ofstream(dir + "/rigs.json") << R"({"rigs": [{"id": "a", "device": "/dev/x", "baud": 12, "preset": "cauca-lowcost"}]})";
  maglev::server::ServerOptions o;
  o.rigs = dir + "/rigs.json";
  o.database = dir + "/lab.sqlite";
  o.migrations = migrations_dir();
  try {
    maglev::server::LabServer s(o, [](const std::string&) {});
    ADD_FAILURE() << "a bad rig file was accepted";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("rigs[0].baud"), std::string::npos) << e.what();
  }
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

// The control of a rig session answers at once (the loop runs on the rig's station, here the
// server's own), and a change or a stop lands at the next sample boundary the station reaches
// after it was asked: after the sample the session had published (requested_at_sample), at the
// sample the station reports, as the viewers' events and the stored run show.
TEST(RigSession, StatusChangesAndStopAnswerAtOnceAndLandAtTheStationsNextSample) {
  const json doc = cauca_document(20.0);
  maglev::rig::Emulator emu(emulator_options(doc));
  emu.start();
  RigLab lab(emu.pty_path());
  auto ana = lab.login("ana");
  lab.wait_state(ana, "online");
  ana.request(http::verb::post, "/api/rigs/cauca-1/queue");
  json s = create_rig_session(ana, doc, true);
  const std::string id = s["id"];
  Viewer v(lab.server->port(), id, ana.cookie);
  std::thread reader([&] { v.read_all(30.0); });
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  using clock = std::chrono::steady_clock;
  auto timed = [&](http::verb m, const std::string& target, const std::string& body, double* seconds) {
    const auto t0 = clock::now();
    auto r = ana.request(m, target, body);
    *seconds = std::chrono::duration<double>(clock::now() - t0).count();
    return r;
  };
  double worst_status = 0, t = 0;
  for (int i = 0; i < 20; ++i) {
    auto r = timed(http::verb::get, "/api/sessions/" + id, "", &t);
    ASSERT_EQ(r.status, 200);
    EXPECT_EQ(r.js()["state"], "running");
    worst_status = std::max(worst_status, t);
  }
  // two changes of the setpoint, each at the next sample
  std::vector<json> changes;
  double worst_change = 0;
  for (double setpoint : {0.0055, 0.0045}) {
    auto r = timed(http::verb::post, "/api/sessions/" + id + "/changes",
                   json{{"reference", {{"type", "constant"}, {"value_m", setpoint}}}}.dump(), &t);
    ASSERT_EQ(r.status, 200) << r.body;
    const json c = r.js();
    EXPECT_EQ(c["pending"], true) << c.dump();
    EXPECT_TRUE(c["requested_at_sample"].is_number()) << c.dump();
    EXPECT_FALSE(c.contains("sample")) << "the station chooses the sample: " << c.dump();
    changes.push_back(c);
    worst_change = std::max(worst_change, t);
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
  }
  auto r = timed(http::verb::post, "/api/sessions/" + id + "/stop", "", &t);
  ASSERT_EQ(r.status, 200) << r.body;
  const double stop_s = t;
  EXPECT_EQ(r.js()["stopping"], true) << r.body;
  EXPECT_EQ(r.js()["pending"], true) << r.body;
  reader.join();
  long stop_at = -1;
  for (const auto& e : v.events)
    if (e["event"] == "stopped") stop_at = e["sample"];
  std::printf("rig session: status at worst %.4f s, changes at worst %.4f s, stop %.4f s; stop at sample %ld\n",
              worst_status, worst_change, stop_s, stop_at);
  // loose wall-clock bounds: no answer waits for the rig (before, a stop took up to seconds)
  EXPECT_LT(worst_status, 0.5);
  EXPECT_LT(worst_change, 0.5);
  EXPECT_LT(stop_s, 0.5);
  const json run = lab.run_summary(ana, s["run_id"]);
  EXPECT_EQ(run["outcome"], "stopped") << run.dump();
  EXPECT_EQ(run["samples_done"], stop_at) << "the stop lands at the sample the station reported";
  const json stored = ana.request(http::verb::get, "/api/runs/" + std::to_string(s["run_id"].get<int>())).js();
  ASSERT_EQ(stored["changes"].size(), 2u) << stored["changes"].dump();
  EXPECT_GT(stop_at, stored["changes"][1]["sample"].get<long>());
  const json trace = ana.request(http::verb::get, "/api/runs/" + std::to_string(s["run_id"].get<int>()) + "/trace.json").js();
  EXPECT_EQ(trace["rows"], stop_at);
  const auto ref = column_of(trace, "reference_m");
  for (size_t i = 0; i < 2; ++i) {
    const long k = stored["changes"][i]["sample"];
    EXPECT_GT(k, changes[i]["requested_at_sample"].get<long>()) << "a change lands after the sample it was asked at";
    ASSERT_LT(static_cast<size_t>(k), ref.size());
    const double value = changes[i]["reference"]["value_m"];
    EXPECT_NE(ref[static_cast<size_t>(k) - 1], value) << "sample " << k - 1 << " is before the change";
    EXPECT_EQ(ref[static_cast<size_t>(k)], value) << "the change is in effect at sample " << k;
  }
  bool event_at_k = false;
  for (const auto& e : v.events)
    if (e["event"] == "changed") event_at_k = event_at_k || e["sample"] == stored["changes"][0]["sample"];
  EXPECT_TRUE(event_at_k) << "the viewers are told the sample the station applied it at";
}

// A rig with a weaker actuator than its preset's: the trace holds the command the rig applied,
// saturated and saturation_fraction count the rig's clamps, and the viewers' hello gives the
// rig's own range.
TEST(RigSession, TheTraceHoldsWhatTheRigAppliedAndItsClampsAreSaturation) {
  const json doc = cauca_document(2.0);
  auto eo = emulator_options(doc);
  eo.command_max = 0.4;   // the preset allows up to 1, and lifting from the floor asks for about 0.49
  maglev::rig::Emulator emu(eo);
  emu.start();
  RigLab lab(emu.pty_path());
  auto ana = lab.login("ana");
  const json rig = lab.wait_state(ana, "online");
  EXPECT_NEAR(rig["command_max"].get<double>(), 0.4, 1e-7);
  ana.request(http::verb::post, "/api/rigs/cauca-1/queue");
  json s = create_rig_session(ana, doc, false);
  Viewer v(lab.server->port(), s["id"], ana.cookie);
  ASSERT_FALSE(v.handshake_error());
  ana.request(http::verb::post, "/api/sessions/" + s["id"].get<std::string>() + "/start");
  v.read_all(20.0);
  EXPECT_NEAR(v.hello["output_max"].get<double>(), 0.4, 1e-7) << v.hello.dump();
  EXPECT_NEAR(v.hello["rig_command_max"].get<double>(), 0.4, 1e-7);
  const json run = lab.run_summary(ana, s["run_id"]);
  const json trace = ana.request(http::verb::get, "/api/runs/" + std::to_string(s["run_id"].get<int>()) + "/trace.json").js();
  const auto u = column_of(trace, "command");
  const auto sat = column_of(trace, "saturated");
  ASSERT_FALSE(u.empty());
  double u_max = 0;
  long saturated = 0;
  for (size_t k = 0; k < u.size(); ++k) {
    u_max = std::max(u_max, u[k]);
    if (sat[k] != 0.0) ++saturated;
  }
  const long clamped = run["metrics"]["rig_commands_clamped"];
  std::printf("rig limited to 0.4: command at most %.9g, %ld samples saturated, %ld clamped by the rig\n", u_max,
              saturated, clamped);
  EXPECT_GT(clamped, 0) << "the controller asked for more than the rig has";
  EXPECT_LE(u_max, static_cast<double>(0.4f)) << "the trace holds what the rig applied";
  EXPECT_GE(saturated, clamped) << "every clamp of the rig is a saturated sample";
  EXPECT_NEAR(run["metrics"]["saturation_fraction"].get<double>(), static_cast<double>(saturated) / static_cast<double>(u.size()),
              1e-9);
  EXPECT_EQ(emu.stats().commands_out_of_range, 0) << "nothing outside the rig's range reached it";
}
