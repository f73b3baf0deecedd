// maglev-lab healthcheck: asks a running server for GET /healthz and exits 0 when it answers 200.
// The container's HEALTHCHECK (Dockerfile), so that the runtime image needs no curl. The server
// is found with the serve options (--address, --port, or MAGLEV_ADDRESS / MAGLEV_PORT / the
// config file, as `serve` reads them); an address that listens on every interface (0.0.0.0, ::)
// is asked on loopback.
#include "commands.h"

#include "maglev/server/options.h"

#include <netdb.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fcntl.h>
#include <iostream>
#include <map>
#include <string>
#include <vector>

extern char** environ;

namespace maglev::cli {
namespace {

using Clock = std::chrono::steady_clock;

int ms_left(Clock::time_point end) {
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - Clock::now()).count();
  return left > 0 ? static_cast<int>(left) : 0;
}

// Connects to host:port before `end`; returns the socket or -1 (with `error` set).
int connect_to(const std::string& host, const std::string& port, Clock::time_point end, std::string& error) {
  addrinfo hints{};
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  if (int rc = getaddrinfo(host.c_str(), port.c_str(), &hints, &found); rc != 0) {
    error = std::string("cannot resolve ") + host + ": " + gai_strerror(rc);
    return -1;
  }
  int fd = -1;
  for (addrinfo* a = found; a && fd < 0; a = a->ai_next) {
    fd = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, a->ai_protocol);
    if (fd < 0) continue;
    if (connect(fd, a->ai_addr, a->ai_addrlen) != 0) {
      bool ok = false;
      if (errno == EINPROGRESS) {
        pollfd p{fd, POLLOUT, 0};
        int soerr = 0;
        socklen_t len = sizeof soerr;
        ok = poll(&p, 1, ms_left(end)) == 1 && getsockopt(fd, SOL_SOCKET, SO_ERROR, &soerr, &len) == 0 && soerr == 0;
        if (!ok) error = "cannot connect to " + host + ":" + port + ": " + (soerr ? std::strerror(soerr) : "timed out");
      } else {
        error = "cannot connect to " + host + ":" + port + ": " + std::strerror(errno);
      }
      if (!ok) {
        close(fd);
        fd = -1;
      }
    }
  }
  freeaddrinfo(found);
  return fd;
}

}  // namespace

int healthcheck(int argc, char** argv) {
  using namespace maglev::server;
  std::vector<std::string> args;
  double timeout_s = 5.0;
  std::string path = "/healthz";
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if ((a == "--timeout" || a == "--path") && i + 1 < argc) {
      (a == "--timeout" ? void(timeout_s = std::atof(argv[++i])) : void(path = argv[++i]));
    } else {
      args.push_back(a);
    }
  }
  std::map<std::string, std::string> env;
  for (char** e = environ; e && *e; ++e) {
    const std::string kv(*e);
    if (auto eq = kv.find('='); eq != std::string::npos) env[kv.substr(0, eq)] = kv.substr(eq + 1);
  }
  ServerOptions options;
  try {
    bool help = false;
    options = parse_server_options(args, env, &help);
    if (help) {
      std::cout << "usage: maglev-lab healthcheck [--address A] [--port N] [--path /healthz] [--timeout S]\n"
                   "  exits 0 when the server of these serve options (or MAGLEV_ADDRESS/MAGLEV_PORT)\n"
                   "  answers HTTP 200 on the path, 1 otherwise\n";
      return 0;
    }
  } catch (const OptionsError& e) {
    std::cerr << "maglev-lab healthcheck: " << e.what() << "\n";
    return 2;
  }
  std::string host = options.address;
  if (host.empty() || host == "0.0.0.0") host = "127.0.0.1";
  if (host == "::" || host == "[::]") host = "::1";
  const std::string port = std::to_string(options.port);
  const auto end = Clock::now() + std::chrono::milliseconds(static_cast<long>(timeout_s * 1000));
  std::string error;
  const int fd = connect_to(host, port, end, error);
  if (fd < 0) {
    std::cerr << "maglev-lab healthcheck: " << error << "\n";
    return 1;
  }
  const std::string request = "GET " + path + " HTTP/1.1\r\nHost: " + host + ":" + port +
                              "\r\nConnection: close\r\nUser-Agent: maglev-lab-healthcheck\r\n\r\n";
  size_t sent = 0;
  std::string response;
  while (sent < request.size()) {
    pollfd p{fd, POLLOUT, 0};
    if (poll(&p, 1, ms_left(end)) != 1) break;
    const auto n = send(fd, request.data() + sent, request.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) break;
    sent += static_cast<size_t>(n);
  }
  while (sent == request.size() && response.find("\r\n") == std::string::npos) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, ms_left(end)) != 1) break;
    char buf[1024];
    const auto n = recv(fd, buf, sizeof buf, 0);
    if (n <= 0) break;
    response.append(buf, static_cast<size_t>(n));
  }
  close(fd);
  const std::string status_line = response.substr(0, response.find("\r\n"));
  if (status_line.rfind("HTTP/1.", 0) == 0 && status_line.size() >= 12 && status_line.compare(9, 3, "200") == 0) {
    std::cout << "maglev-lab healthcheck: http://" << host << ":" << port << path << " answered 200\n";
    return 0;
  }
  std::cerr << "maglev-lab healthcheck: http://" << host << ":" << port << path << " answered "
            << (status_line.empty() ? std::string("nothing") : "'" + status_line + "'") << "\n";
  return 1;
}

}  // namespace maglev::cli
