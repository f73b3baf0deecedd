// Shared helpers of the rig tests: the emulator in-process or as a child process, a connected
// rig (link + handshake + plant), the cauca PD document.
#pragma once

#include "test_paths.h"
#include "maglev/config/experiment.h"
#include "maglev/rig/emulator.h"
#include "maglev/rig/rig_plant.h"
#include "maglev/rig/serial_link.h"
#include "maglev/sim/simulated_rig.h"

#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

extern char** environ;

namespace maglev::rig::test {

inline nlohmann::json read_json(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return nlohmann::json::parse(ss.str());
}

// examples/cauca_pd_table4.json: cauca-lowcost, the PD of the paper's Table 4, 8 mm → 5 mm.
inline nlohmann::json cauca_pd_document(double duration_s) {
  nlohmann::json d = read_json(std::string(MAGLEV_SOURCE_DIR) + "/examples/cauca_pd_table4.json");
  d["duration_s"] = duration_s;
  return d;
}

inline RigConfig config_for(const std::string& device, const std::string& preset = "cauca-lowcost") {
  RigConfig c;
  c.id = "test-rig";
  c.device = device;
  c.preset = preset;
  return c;
}

// maglev-rig-emulator as a child process; its stderr goes to a file read by stderr_text().
class ChildEmulator {
 public:
  explicit ChildEmulator(const std::vector<std::string>& args) {
    int out[2];
    if (::pipe(out) != 0) throw std::runtime_error("pipe failed");
    err_path_ = ::testing::TempDir() + "rig_emulator_stderr_" + std::to_string(::getpid()) + "_" +
                std::to_string(counter()++) + ".txt";
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, out[1], 1);
    posix_spawn_file_actions_addclose(&fa, out[0]);
    posix_spawn_file_actions_addopen(&fa, 2, err_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    std::vector<std::string> all = {MAGLEV_RIG_EMULATOR_BIN};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    const int rc = ::posix_spawn(&pid_, MAGLEV_RIG_EMULATOR_BIN, &fa, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    ::close(out[1]);
    if (rc != 0) {
      ::close(out[0]);
      throw std::runtime_error("posix_spawn of the emulator failed");
    }
    out_ = out[0];
    // the first line on stdout: "pty: /dev/pts/N"
    std::string line;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (line.find('\n') == std::string::npos && std::chrono::steady_clock::now() < deadline) {
      pollfd p{out_, POLLIN, 0};
      if (::poll(&p, 1, 100) <= 0) continue;
      char buf[256];
      const ssize_t n = ::read(out_, buf, sizeof buf);
      if (n <= 0) break;
      line.append(buf, static_cast<size_t>(n));
    }
    if (line.rfind("pty: ", 0) != 0 || line.find('\n') == std::string::npos)
      throw std::runtime_error("the emulator did not print its pty line; got '" + line + "', stderr: " + stderr_text());
    pty_ = line.substr(5, line.find('\n') - 5);
  }
  ~ChildEmulator() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      wait();
    }
    if (out_ >= 0) ::close(out_);
    ::unlink(err_path_.c_str());
  }
  const std::string& pty() const { return pty_; }
  pid_t pid() const { return pid_; }
  void kill(int sig) { ::kill(pid_, sig); }
  // Waits for the child; returns its wait status.
  int wait() {
    int status = 0;
    if (pid_ > 0) {
      ::waitpid(pid_, &status, 0);
      pid_ = -1;
      status_ = status;
    }
    return status_;
  }
  std::string stderr_text() const {
    std::ifstream in(err_path_);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  }

 private:
  static int& counter() {
    static int c = 0;
    return c;
  }
  pid_t pid_ = -1;
  int out_ = -1;
  int status_ = 0;
  std::string pty_, err_path_;
};

// A link to a pty, the handshake done.
struct Connected {
  std::unique_ptr<SerialLink> link;
  RigHello hello;
  RigConfig config;
};

inline Connected connect(const std::string& pty, const std::string& preset = "cauca-lowcost") {
  Connected c;
  c.link = std::make_unique<SerialLink>(pty, 115200);
  c.hello = handshake(*c.link, std::chrono::seconds(5));
  c.config = config_for(pty, preset);
  return c;
}

inline EmulatorOptions emulator_options(double duration_s = 3.0) {
  EmulatorOptions o;
  o.document = cauca_pd_document(duration_s);
  o.rig_id = "test-rig";
  return o;
}

}  // namespace maglev::rig::test
