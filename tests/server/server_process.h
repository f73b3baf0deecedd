// The real maglev-lab binary as a child process, for the tests that kill, restart or back up a
// running server (crash_test.cpp, backup_test.cpp). Its stdout is read line by line; the
// constructor waits for the "serving" line and takes the port from it.
#pragma once

#include "lab_client.h"

#include <chrono>
#include <csignal>
#include <fcntl.h>
#include <fstream>
#include <poll.h>
#include <regex>
#include <stdexcept>
#include <string>
#include <sys/wait.h>
#include <unistd.h>
#include <vector>

namespace lab_test {

class ServerProcess {
 public:
  // `maglev-lab serve` on a free loopback port with the database `db`, the repository's
  // migrations, `web_root`, minimal password hashing cost and 100 sessions per user.
  // `extra`: more options, after those (a later one wins).
  ServerProcess(const std::string& db, const std::string& web_root, double startup_timeout_s = 30.0,
                const std::vector<std::string>& extra = {}) {
    int fds[2];
    if (pipe(fds) != 0) throw std::runtime_error("pipe");
    pid_ = fork();
    if (pid_ == 0) {
      dup2(fds[1], 1);
      close(fds[0]);
      close(fds[1]);
      const std::string mig = migrations_dir();
      std::vector<std::string> args = {MAGLEV_LAB_BIN, "serve", "--port", "0", "--database", db, "--migrations", mig,
                                       "--web-root", web_root, "--password-cost", "minimal", "--max-sessions-per-user",
                                       "100"};
      args.insert(args.end(), extra.begin(), extra.end());
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(MAGLEV_LAB_BIN, argv.data());
      _exit(127);
    }
    close(fds[1]);
    out_ = fds[0];
    fcntl(out_, F_SETFL, O_NONBLOCK);
    const std::regex serving("serving http://127\\.0\\.0\\.1:([0-9]+)");
    std::string line;
    while (read_line(line, startup_timeout_s)) {
      lines.push_back(line);
      std::smatch m;
      if (std::regex_search(line, m, serving)) {
        port = static_cast<unsigned short>(std::stoi(m[1]));
        break;
      }
    }
  }
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;
  ~ServerProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    close(out_);
  }
  void kill_hard() {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    pid_ = -1;
  }
  // SIGTERM and wait; the exit status as waitpid gives it.
  int terminate() {
    kill(pid_, SIGTERM);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    return status;
  }
  // The next line of the server's stdout, waiting at most timeout_s.
  bool read_line(std::string& line, double timeout_s) {
    line.clear();
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(static_cast<long>(timeout_s * 1000));
    for (;;) {
      if (auto nl = buffer_.find('\n'); nl != std::string::npos) {
        line = buffer_.substr(0, nl);
        buffer_.erase(0, nl + 1);
        return true;
      }
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now()).count();
      if (left <= 0) return false;
      pollfd p{out_, POLLIN, 0};
      if (poll(&p, 1, static_cast<int>(left)) <= 0) return false;
      char buf[4096];
      const auto n = read(out_, buf, sizeof buf);
      if (n <= 0) return false;
      buffer_.append(buf, static_cast<size_t>(n));
    }
  }

  unsigned short port = 0;
  std::vector<std::string> lines;   // stdout up to and including the "serving" line

 private:
  pid_t pid_ = -1;
  int out_ = -1;
  std::string buffer_;
};

// An example document of examples/ with its duration set.
inline json example_document(const std::string& name, double duration_s) {
  std::ifstream in(std::string(MAGLEV_SOURCE_DIR) + "/examples/" + name);
  json doc = json::parse(in);
  doc["duration_s"] = duration_s;
  return doc;
}

}  // namespace lab_test
