// Test clients for the lab server over loopback: a synchronous HTTP client and a WebSocket
// viewer (Boost.Beast), and a LabServer run on its own thread.
#pragma once

#include "test_paths.h"
#include "maglev/server/server.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>
#include <unistd.h>

namespace lab_test {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using nlohmann::json;

inline std::string migrations_dir() {
  if (const char* m = std::getenv("MAGLEV_MIGRATIONS")) return m;
  return std::string(MAGLEV_SOURCE_DIR) + "/migrations";
}

struct Reply {
  int status = 0;
  std::string body;
  std::map<std::string, std::string> headers;   // the first of each name (Set-Cookie: the session's)
  std::vector<std::string> set_cookies;          // every Set-Cookie
  // "name=value" of the Set-Cookie of that name, or "".
  std::string cookie(const std::string& name) const {
    for (const auto& c : set_cookies)
      if (c.rfind(name + "=", 0) == 0) return c.substr(0, c.find(';'));
    return "";
  }
  json js() const { return json::parse(body, nullptr, false); }
};

class HttpClient {
 public:
  explicit HttpClient(unsigned short port, std::string source_address = "") : port_(port), source_(std::move(source_address)) {}
  std::string cookie;   // "maglev_session=..." once logged in
  std::string bearer;

  // A connection to the server from source_address (another loopback address, 127.0.0.2, stands
  // in for a second client machine).
  void connect(beast::tcp_stream& stream) {
    if (!source_.empty()) {
      stream.socket().open(tcp::v4());
      stream.socket().bind(tcp::endpoint(net::ip::make_address(source_), 0));
    }
    stream.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port_));
  }

  // extra headers replace the defaults; an extra "Content-Type" of "" sends none.
  Reply request(http::verb method, const std::string& target, const std::string& body = "",
                std::map<std::string, std::string> extra = {}) {
    net::io_context ioc;
    beast::tcp_stream stream(ioc);
    connect(stream);
    http::request<http::string_body> req{method, target, 11};
    req.set(http::field::host, "127.0.0.1:" + std::to_string(port_));
    if (!cookie.empty()) req.set(http::field::cookie, cookie);
    if (!bearer.empty()) req.set(http::field::authorization, "Bearer " + bearer);
    if (!body.empty() || method == http::verb::post) {
      req.set(http::field::content_type, "application/json");
      req.body() = body;
      req.prepare_payload();
    }
    for (auto& [k, v] : extra) {
      if (v.empty()) req.erase(k);
      else req.set(k, v);
    }
    beast::error_code write_error;
    http::write(stream, req, write_error);   // a refused body may be cut short: read the answer anyway
    beast::flat_buffer buffer;
    http::response_parser<http::string_body> parser;
    parser.body_limit(1ull << 30);
    http::read(stream, buffer, parser);
    auto res = parser.release();
    Reply r;
    r.status = static_cast<int>(res.result_int());
    r.body = res.body();
    for (auto& f : res) {
      const std::string name(f.name_string());
      if (name == "Set-Cookie") r.set_cookies.emplace_back(f.value());
      r.headers.emplace(name, std::string(f.value()));
    }
    beast::error_code ec;
    stream.socket().shutdown(tcp::socket::shutdown_both, ec);
    return r;
  }
  // Sends `bytes` as they are and reads one answer (status 0 when the server closed without one).
  Reply raw(const std::string& bytes) {
    net::io_context ioc;
    beast::tcp_stream stream(ioc);
    connect(stream);
    stream.expires_after(std::chrono::seconds(30));
    beast::error_code ec;
    net::write(stream, net::buffer(bytes), ec);   // the server may answer (and close) before it has read it all
    beast::flat_buffer buffer;
    http::response_parser<http::string_body> parser;
    parser.body_limit(1ull << 30);
    http::read(stream, buffer, parser, ec);
    Reply r;
    if (ec && !parser.is_header_done()) return r;
    auto res = parser.release();
    r.status = static_cast<int>(res.result_int());
    r.body = res.body();
    for (auto& f : res) {
      const std::string name(f.name_string());
      if (name == "Set-Cookie") r.set_cookies.emplace_back(f.value());
      r.headers.emplace(name, std::string(f.value()));
    }
    return r;
  }
  Reply get(const std::string& t) { return request(http::verb::get, t); }
  Reply post(const std::string& t, const std::string& body = "") { return request(http::verb::post, t, body); }
  Reply post(const std::string& t, const json& body) { return request(http::verb::post, t, body.dump()); }
  Reply del(const std::string& t) { return request(http::verb::delete_, t); }

  // Signs in (with the device cookie of an earlier sign-in, as a browser sends it to
  // /api/login) and keeps the session and device cookies.
  Reply login(const std::string& user, const std::string& password) {
    std::map<std::string, std::string> extra;
    if (!device.empty()) extra["Cookie"] = device + (cookie.empty() ? "" : "; " + cookie);
    Reply r = request(http::verb::post, "/api/login", json{{"username", user}, {"password", password}}.dump(), extra);
    if (auto s = r.cookie("maglev_session"); !s.empty()) cookie = s;
    if (auto d = r.cookie("maglev_device"); !d.empty()) device = d;
    return r;
  }
  std::string device;   // "maglev_device=..." once signed in

 private:
  unsigned short port_;
  std::string source_;
};

// A WebSocket viewer of one session: collects the hello, the event messages and every sample.
class Viewer {
 public:
  // receive_buffer_bytes > 0 shrinks the socket's receive buffer (a slow viewer).
  Viewer(unsigned short port, const std::string& session, const std::string& cookie, const std::string& origin = "",
         int receive_buffer_bytes = 0)
      : ws_(ioc_) {
    auto& layer = beast::get_lowest_layer(ws_);
    if (receive_buffer_bytes > 0) {
      layer.socket().open(tcp::v4());
      layer.socket().set_option(net::socket_base::receive_buffer_size(receive_buffer_bytes));
    }
    layer.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
    ws_.set_option(beast::websocket::stream_base::decorator([cookie, origin](beast::websocket::request_type& req) {
      if (!cookie.empty()) req.set(http::field::cookie, cookie);
      if (!origin.empty()) req.set(http::field::origin, origin);
    }));
    ws_.handshake(res_, "127.0.0.1:" + std::to_string(port), "/api/sessions/" + session + "/stream", ec_);
  }
  beast::error_code handshake_error() const { return ec_; }
  int handshake_status() const { return static_cast<int>(res_.result_int()); }

  // Reads until the server closes (the session ended) or the timeout passes.
  void read_all(double timeout_s = 30.0) {
    beast::get_lowest_layer(ws_).expires_after(std::chrono::milliseconds(static_cast<long>(timeout_s * 1000)));
    for (;;) {
      beast::flat_buffer buf;
      beast::error_code ec;
      ws_.read(buf, ec);
      if (ec) return;
      const std::string data = beast::buffers_to_string(buf.data());
      if (!ws_.got_text()) {
        ASSERT_GE(data.size(), 24u);
        std::uint32_t magic, cols, rows, dropped;
        std::uint64_t first;
        std::memcpy(&magic, data.data(), 4);
        std::memcpy(&cols, data.data() + 4, 4);
        std::memcpy(&first, data.data() + 8, 8);
        std::memcpy(&rows, data.data() + 16, 4);
        std::memcpy(&dropped, data.data() + 20, 4);
        ASSERT_EQ(magic, 0x31464C4Du);
        ASSERT_EQ(data.size(), 24u + std::size_t{rows} * cols * 8);
        columns = cols;
        frames.push_back({first, rows});
        arrivals.push_back(std::chrono::steady_clock::now());
        dropped_reported = dropped;
        const size_t n = std::size_t{rows} * cols;
        const size_t at = values.size();
        values.resize(at + n);
        std::memcpy(values.data() + at, data.data() + 24, n * 8);
      } else {
        texts.push_back(data);
        json m = json::parse(data);
        if (m["type"] == "hello") hello = m;
        else if (m["type"] == "events")
          for (auto& e : m["events"]) events.push_back(e);
      }
    }
  }
  // Sends a text message; returns the error of the write (if any).
  beast::error_code send_text(const std::string& text) {
    beast::error_code ec;
    ws_.text(true);
    ws_.write(net::buffer(text), ec);
    return ec;
  }
  json hello;
  std::vector<json> events;
  std::vector<std::string> texts;   // every text message, raw
  std::vector<std::pair<std::uint64_t, std::uint32_t>> frames;   // first sample, rows
  std::vector<std::chrono::steady_clock::time_point> arrivals;   // when each frame was read
  std::vector<double> values;                                    // every row received, row-major
  std::uint32_t columns = 0;
  std::uint32_t dropped_reported = 0;

 private:
  net::io_context ioc_;
  beast::websocket::stream<beast::tcp_stream> ws_;
  beast::websocket::response_type res_;
  beast::error_code ec_;
};

// A LabServer on a free loopback port with a fresh database in a temp folder.
// Runs a shell command; its output (stdout and stderr) and exit status.
inline std::string run_command(const std::string& cmd, int* status) {
  std::string out;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  char buf[512];
  while (p && fgets(buf, sizeof buf, p)) out += buf;
  *status = p ? pclose(p) : -1;
  return out;
}

class RunningServer {
 public:
  // minimal_hashing: argon2id at its minimal cost (fast tests); false keeps o.password_cost.
  explicit RunningServer(maglev::server::ServerOptions o = {}, bool minimal_hashing = true) {
    char tmpl[] = "/tmp/maglev-server-test-XXXXXX";
    dir_ = mkdtemp(tmpl);
    o.address = "127.0.0.1";
    o.port = 0;
    if (o.database == maglev::server::ServerOptions{}.database) o.database = dir_ + "/lab.sqlite";
    o.migrations = migrations_dir();
    if (minimal_hashing) o.password_cost = "minimal";
    o.demo_accounts = false;
    o.web_root = dir_ + "/web";
    options = o;
    server_ = std::make_unique<maglev::server::LabServer>(o, [](const std::string&) {});
    thread_ = std::thread([this] { server_->run(false); });
  }
  ~RunningServer() {
    server_->stop();
    thread_.join();
    server_.reset();
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  unsigned short port() const { return server_->port(); }
  maglev::server::LabServer& server() { return *server_; }
  const std::string& dir() const { return dir_; }
  // Creates a user directly in the store (minimal password cost).
  void add_user(const std::string& name, maglev::server::Role role, const std::string& password) {
    server_->store().create_user(name, role, maglev::server::hash_password(password, maglev::server::HashCost::minimal), 0);
  }
  maglev::server::ServerOptions options;

 private:
  std::string dir_;
  std::unique_ptr<maglev::server::LabServer> server_;
  std::thread thread_;
};

}  // namespace lab_test
