// A rig station and its rig for the tests: maglev-rig-emulator's options for a rig, `maglev-lab
// rig-station` as a child process, and a wait for a rig's state in GET /api/rigs. Shared by the
// station sessions' tests (station_session_test.cpp) and the cluster's (cluster_station_test.cpp).
#pragma once

#include "lab_client.h"

#include "maglev/rig/emulator.h"

#include <gtest/gtest.h>

#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <fstream>
#include <string>
#include <thread>

namespace lab_test {

inline maglev::rig::EmulatorOptions emulator_options(const std::string& id) {
  maglev::rig::EmulatorOptions eo;
  eo.preset = "cauca-lowcost";
  eo.rig_id = id;
  eo.document = example_document("cauca_pd_table4.json", 1.0);
  eo.watchdog_ms = 1000;   // a loaded machine's pty stalls are not the firmware watchdog's business here
  return eo;
}

// `maglev-lab rig-station` as a child process, its output in dir/NAME.log.
class StationProcess {
 public:
  StationProcess(const std::string& dir, const std::string& name, const std::string& url, const std::string& token,
                 const std::string& rig_id, const std::string& pty, double grace_s = 2.0) {
    token_file_ = dir + "/" + name + ".token";
    std::ofstream(token_file_) << token << "\n";
    rigs_file_ = dir + "/" + name + ".rigs.json";
    std::ofstream(rigs_file_) << json{{"rigs", {{{"id", rig_id}, {"device", pty}, {"preset", "cauca-lowcost"}}}}}.dump();
    spool = dir + "/" + name + ".spool.sqlite";
    log = dir + "/" + name + ".log";
    url_ = url;
    grace_ = std::to_string(grace_s);
    start();
  }
  ~StationProcess() { kill_hard(); }
  void start() {
    pid_ = fork();
    if (pid_ == 0) {
      prctl(PR_SET_PDEATHSIG, SIGKILL);   // never outlives the test (it would open the next test's ptys)
      FILE* f = std::fopen(log.c_str(), "a");
      if (f) {
        dup2(fileno(f), 1);
        dup2(fileno(f), 2);
      }
      // The station's missing-sample timeout is 200 periods here, as the rig tests' server's:
      // a loaded machine delays a pty's data by tens of milliseconds now and then.
      execl(MAGLEV_LAB_BIN, MAGLEV_LAB_BIN, "rig-station", "--server", url_.c_str(), "--token-file", token_file_.c_str(),
            "--rigs", rigs_file_.c_str(), "--spool", spool.c_str(), "--grace-s", grace_.c_str(), "--sample-timeout-periods",
            "200", static_cast<char*>(nullptr));
      _exit(127);
    }
  }
  void kill_hard() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
      pid_ = -1;
    }
  }
  bool running() const { return pid_ > 0 && waitpid(pid_, nullptr, WNOHANG) == 0; }
  std::string log_text() const {
    std::ifstream in(log);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }
  std::string spool, log;

 private:
  std::string token_file_, rigs_file_, url_, grace_;
  pid_t pid_ = -1;
};

// Polls GET /api/rigs until the rig is in `state`; returns its JSON (null on timeout).
inline json wait_rig(HttpClient& c, const std::string& id, const std::string& state, double timeout_s = 20) {
  const auto t0 = std::chrono::steady_clock::now();
  json last;
  while (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < timeout_s) {
    const json all = c.get("/api/rigs").js();
    for (const auto& r : all["rigs"])
      if (r["id"] == id) {
        last = r;
        if (r["state"] == state) return r;
      }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ADD_FAILURE() << "rig " << id << " never became " << state << ": " << last.dump();
  return nullptr;
}

}  // namespace lab_test
