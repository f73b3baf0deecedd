// Debian's nginx with the repository's deploy/nginx.conf in front of lab servers on loopback
// ports, as a child process for the tests (cluster_process_test.cpp, rig/cluster_station_test.cpp).
#pragma once

#include "lab_client.h"

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

namespace lab_test {

namespace fs = std::filesystem;

inline std::string temp_dir(const std::string& what) {
  std::string tmpl = "/tmp/maglev-" + what + "-XXXXXX";
  return mkdtemp(tmpl.data());
}

inline unsigned short free_port() {
  boost::asio::io_context ioc;
  boost::asio::ip::tcp::acceptor a(ioc, {boost::asio::ip::make_address("127.0.0.1"), 0});
  return a.local_endpoint().port();
}

// nginx with the repository's deploy/nginx.conf, its upstreams the given ports.
class Nginx {
 public:
  explicit Nginx(const std::vector<unsigned short>& servers) : dir_(temp_dir("nginx")) {
    fs::create_directories(fs::path(dir_) / "tmp");
    fs::copy_file(fs::path(MAGLEV_SOURCE_DIR) / "deploy" / "nginx.conf", fs::path(dir_) / "nginx.conf");
    std::ofstream up(fs::path(dir_) / "maglev-upstreams.conf");
    up << "upstream maglev_lab {\n";
    for (auto p : servers) up << "  server 127.0.0.1:" << p << " max_fails=1 fail_timeout=5s;\n";
    up << "}\n";
    port = free_port();
    std::ofstream(fs::path(dir_) / "maglev-listen.conf") << "listen 127.0.0.1:" << port << ";\n";
    up.close();
    pid_ = fork();
    if (pid_ == 0) {
      const std::string conf = dir_ + "/nginx.conf";
      execlp("nginx", "nginx", "-p", dir_.c_str(), "-c", conf.c_str(), "-g", "daemon off;",
             static_cast<char*>(nullptr));
      _exit(127);
    }
    // Ready when it answers.
    for (int i = 0; i < 100; ++i) {
      try {
        if (HttpClient(port).get("/healthz").status != 0) return;
      } catch (const std::exception&) {
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ADD_FAILURE() << "nginx did not start (is Debian's nginx installed? scripts/install-deps.sh test)";
  }
  ~Nginx() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      waitpid(pid_, nullptr, 0);
    }
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  unsigned short port = 0;

 private:
  std::string dir_;
  pid_t pid_ = -1;
};

}  // namespace lab_test
