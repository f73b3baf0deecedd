// maglev-lab rig-station: the process beside the rigs at a lab site (docs/rig-station.md). It
// keeps one outbound WebSocket to the lab server (ws://, or wss:// with the system's CA
// certificates and host name verification), signs in with its station token, says hello (its
// protocol and software version, the rigs of its rig file), and answers the server's pings. A
// refusal (a token the lab does not know, another protocol) ends the process with the server's
// reason; a lost link is tried again with backoff (1 s doubling to 30 s). The rigs and their
// sessions are the StationRunner's (station_runner.h): it runs each session's loop here, spools
// what it produces, and sends it up whenever a link is up.
#include "commands.h"

#include "maglev/config/json_text.h"
#include "maglev/control/version.h"
#include "maglev/rig/rig_config.h"
#include "maglev/server/station_link.h"
#include "maglev/server/station_runner.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/beast/websocket.hpp>
#include <boost/beast/websocket/ssl.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <chrono>
#include <fstream>
#include <iostream>
#include <optional>
#include <string>
#include <thread>

namespace maglev::cli {

namespace {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;

constexpr const char* kUsage =
    "usage: maglev-lab rig-station --server URL [--token-file PATH] [--rigs FILE] [--spool PATH] [--ca-file PEM]\n"
    "                              [--grace-s S] [--rig-realtime-priority N] [--once]\n"
    "  URL: ws://host:port or wss://host (the lab server, or its TLS proxy)\n"
    "  the token: from --token-file, else MAGLEV_STATION_TOKEN (maglev-lab stations add NAME made it)\n"
    "  --rigs: the rig file of this station's rigs (docs/rig.md)\n"
    "  --spool: the SQLite file that keeps every run's samples and events until the server has\n"
    "           stored them (default maglev-station-spool.sqlite)\n"
    "  --grace-s: a run whose link to the server is down this long ends and its rig goes safe (2)\n"
    "  --sample-timeout-periods: no sample from the rig for this many periods ends a run (3)\n"
    "  --chunk-interval-s: how often a run's samples go up (0.05)\n"
    "  --ca-file: the certificates that verify a wss:// server (default: the system's CAs), for a\n"
    "             lab network whose proxy has a certificate of the department's own CA\n"
    "  --once: no reconnect\n";

struct Server {
  bool tls = false;
  std::string host, port;
};

std::optional<Server> parse_server(const std::string& url, std::string* why) {
  Server s;
  std::string rest;
  if (url.rfind("ws://", 0) == 0) rest = url.substr(5);
  else if (url.rfind("wss://", 0) == 0) s.tls = true, rest = url.substr(6);
  else return *why = "--server must be ws://host:port or wss://host", std::nullopt;
  rest = rest.substr(0, rest.find('/'));
  const auto colon = rest.rfind(':');
  s.host = colon == std::string::npos ? rest : rest.substr(0, colon);
  s.port = colon == std::string::npos ? (s.tls ? "443" : "80") : rest.substr(colon + 1);
  if (s.host.empty() || s.port.empty()) return *why = "--server has no host", std::nullopt;
  return s;
}

// How one link ended.
struct Ended {
  bool refused = false;   // the server does not take this station: do not try again
  bool was_up = false;    // the hello was welcomed
  std::string why;
};

// The way to a link's writes from the runner's threads: posts to the link's io_context while it
// runs, drops the message afterwards (the spool keeps it for the next link).
struct Outlet {
  std::mutex mutex;
  std::function<void(std::string)> post;   // empty once the link has ended
};

// One link over the stream `ws` (plain or TLS), run on `io` until it ends.
template <class Ws>
class Link {
 public:
  Link(net::io_context& io, Ws& ws, const Server& s, std::string token, std::string hello, server::StationRunner& runner)
      : io_(io), ws_(ws), server_(s), token_(std::move(token)), hello_(std::move(hello)), resolver_(io), runner_(runner),
        outlet_(std::make_shared<Outlet>()) {}

  template <class AfterConnect>
  Ended run(AfterConnect after_connect) {
    resolver_.async_resolve(server_.host, server_.port, [&](beast::error_code ec, tcp::resolver::results_type found) {
      if (ec) return end("resolving " + server_.host + ": " + ec.message());
      beast::get_lowest_layer(ws_).expires_after(std::chrono::seconds(10));
      beast::get_lowest_layer(ws_).async_connect(found, [&, after_connect](beast::error_code e, const tcp::endpoint&) {
        if (e) return end("connecting to " + server_.host + ":" + server_.port + ": " + e.message());
        after_connect([&](beast::error_code e2) {
          if (e2) return end("the TLS handshake: " + e2.message());
          handshake();
        });
      });
    });
    io_.run();
    {
      std::lock_guard lock(outlet_->mutex);
      outlet_->post = nullptr;
    }
    runner_.link_down();
    return ended_;
  }

 private:
  void handshake() {
    beast::get_lowest_layer(ws_).expires_never();
    auto timeouts = websocket::stream_base::timeout::suggested(beast::role_type::client);
    // The server pings every 5 s; 20 s without a byte from it and the link is gone. Without
    // keep_alive_pings, Beast (1.81) ends the link 20 s after the handshake whatever it read
    // meanwhile (boostorg/beast#2716); with them, whatever is read restarts the count, and a
    // quiet link gets a ping of this side's at half the time.
    timeouts.idle_timeout = std::chrono::seconds(20);
    timeouts.keep_alive_pings = true;
    ws_.set_option(timeouts);
    ws_.set_option(websocket::stream_base::decorator([this](websocket::request_type& req) {
      req.set(beast::http::field::authorization, "Bearer " + token_);
      req.set(beast::http::field::user_agent, std::string("maglev-lab-rig-station/") + software_version());
    }));
    // The server's pings say the link is alive (a silent one ends the station's run: StationRunner).
    ws_.control_callback([this](websocket::frame_type, beast::string_view) { runner_.heard(); });
    ws_.async_handshake(response_, server_.host, server::kStationLinkPath, [&](beast::error_code ec) {
      if (ec) {
        std::string body = response_.body();
        if (!body.empty()) {
          const auto j = nlohmann::json::parse(body, nullptr, false);
          if (j.is_object() && j.contains("error") && j["error"].is_string()) body = j["error"];
        }
        const auto status = response_.result_int();
        ended_.refused = status == 401 || status == 403;
        return end("the server refused the link (" + std::to_string(status) + "): " + (body.empty() ? ec.message() : body));
      }
      ws_.text(true);
      ws_.read_message_max(server::kMaxStationMessageBytes);
      ws_.async_write(net::buffer(hello_), [&](beast::error_code e, std::size_t) {
        if (e) return end("sending the hello: " + e.message());
        ws_.async_read(buffer_, [&](beast::error_code e2, std::size_t) { on_answer(e2); });
      });
    });
  }

  void on_answer(beast::error_code ec) {
    if (ec) return end("waiting for the server's answer: " + ec.message());
    const auto j = nlohmann::json::parse(beast::buffers_to_string(buffer_.data()), nullptr, false);
    buffer_.consume(buffer_.size());
    auto text = [&](const char* key) {
      return j.is_object() && j.contains(key) && j[key].is_string() ? j[key].get<std::string>() : std::string();
    };
    const std::string type = text("type");
    if (type == "refused") {
      // For now (another server holds the link): tried again; otherwise (revoked, another protocol) given up.
      ended_.refused = !(j.contains("retry") && j["retry"].is_boolean() && j["retry"].get<bool>());
      const std::string error = text("error");
      return end("the server refused this station: " + (error.empty() ? std::string("(no reason)") : error));
    }
    if (type != "welcome") return end("the server's answer is not a welcome");
    ended_.was_up = true;
    std::cout << "connected to " << server_.host << ":" << server_.port << " (maglev-lab " << text("software") << ")"
              << std::endl;
    {
      std::lock_guard lock(outlet_->mutex);
      outlet_->post = [this](std::string t) {
        net::post(io_, [this, t = std::move(t)]() mutable { queue(std::move(t)); });
      };
    }
    runner_.link_up([outlet = outlet_](std::string t) {
      std::lock_guard lock(outlet->mutex);
      if (outlet->post) outlet->post(std::move(t));
    });
    read();
  }

  // What goes to the server, in order, one write at a time (bounded: the spool keeps the rest).
  void queue(std::string text) {
    if (!ended_.why.empty()) return;
    if (out_.size() >= 4096) return end("the server does not read what the station sends");
    out_.push_back(std::move(text));
    if (out_.size() == 1) write_next();
  }
  void write_next() {
    ws_.text(true);
    ws_.async_write(net::buffer(out_.front()), [this](beast::error_code ec, std::size_t) {
      if (ec) return end("sending to the server: " + ec.message());
      out_.pop_front();
      if (!out_.empty()) write_next();
    });
  }

  void read() {
    ws_.async_read(buffer_, [&](beast::error_code ec, std::size_t) {
      if (ec) {
        buffer_.consume(buffer_.size());
        return end(ec == websocket::error::closed ? "the server closed the link" + (refusal_.empty() ? "" : ": " + refusal_)
                                                  : "the link was lost: " + ec.message());
      }
      const std::string text = beast::buffers_to_string(buffer_.data());
      buffer_.consume(buffer_.size());
      nlohmann::json j;
      try {
        j = config::parse_json_text(text);   // bounded depth: the server's text is read like any other
      } catch (const std::exception&) {
        j = nullptr;   // the runner says why below
      }
      // the server ends the link saying why: revoked (do not come back), or replaced by this
      // station's newer link
      if (j.is_object() && j.contains("type") && j["type"] == "refused" && j.contains("error") && j["error"].is_string()) {
        refusal_ = j["error"].get<std::string>();
        if (refusal_.find("revoked") != std::string::npos) ended_.refused = true;
      } else if (const std::string why = runner_.on_message(text); !why.empty()) {
        return end("the server sent " + why);
      }
      read();
    });
  }

  void end(std::string why) {
    if (ended_.why.empty()) ended_.why = std::move(why);
    beast::error_code ignored;
    beast::get_lowest_layer(ws_).socket().close(ignored);
    io_.stop();
  }

  net::io_context& io_;
  Ws& ws_;
  Server server_;
  std::string token_, hello_;
  tcp::resolver resolver_;
  beast::flat_buffer buffer_;
  websocket::response_type response_;
  Ended ended_;
  std::string refusal_;   // what the server said when it ended the link
  server::StationRunner& runner_;
  std::shared_ptr<Outlet> outlet_;
  std::deque<std::string> out_;
};

Ended run_once(const Server& s, const std::string& token, const std::string& hello, server::StationRunner& runner,
               const std::string& ca_file) {
  net::io_context io;
  if (!s.tls) {
    websocket::stream<beast::tcp_stream> ws(io);
    Link link(io, ws, s, token, hello, runner);
    return link.run([](auto then) { then(beast::error_code{}); });
  }
  net::ssl::context ctx(net::ssl::context::tls_client);
  beast::error_code ca_error;
  if (ca_file.empty()) ctx.set_default_verify_paths(ca_error);
  else ctx.load_verify_file(ca_file, ca_error);
  if (ca_error) return {true, false, "cannot read the CA certificates " + (ca_file.empty() ? std::string("of the system") : ca_file) + ": " + ca_error.message()};
  ctx.set_verify_mode(net::ssl::verify_peer);
  websocket::stream<beast::ssl_stream<beast::tcp_stream>> ws(io, ctx);
  if (SSL_ctrl(ws.next_layer().native_handle(), SSL_CTRL_SET_TLSEXT_HOSTNAME, TLSEXT_NAMETYPE_host_name,
               const_cast<char*>(s.host.c_str())) != 1)
    return {false, false, "cannot set the TLS server name"};
  ws.next_layer().set_verify_callback(net::ssl::host_name_verification(s.host));
  Link link(io, ws, s, token, hello, runner);
  return link.run([&ws](auto then) {
    beast::get_lowest_layer(ws).expires_after(std::chrono::seconds(10));
    ws.next_layer().async_handshake(net::ssl::stream_base::client, then);
  });
}

}  // namespace

int rig_station(int argc, char** argv) {
  std::string url, token_file, rigs_file, ca_file;
  server::StationRunnerOptions ro;
  bool once = false;
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](std::string& out) {
      if (i + 1 >= argc) throw std::invalid_argument(a + " needs a value");
      out = argv[++i];
    };
    try {
      if (a == "--help" || a == "-h") {
        std::cout << kUsage;
        return 0;
      } else if (a == "--server") {
        value(url);
      } else if (a == "--token-file") {
        value(token_file);
      } else if (a == "--rigs") {
        value(rigs_file);
      } else if (a == "--ca-file") {
        value(ca_file);
      } else if (a == "--spool") {
        std::string v;
        value(v);
        ro.spool = v;
      } else if (a == "--grace-s" || a == "--rig-realtime-priority" || a == "--chunk-interval-s" ||
                 a == "--sample-timeout-periods") {
        std::string v;
        value(v);
        char* end = nullptr;
        const double x = std::strtod(v.c_str(), &end);
        if (end == v.c_str() || *end != '\0' || !(x >= 0) || x > 3600) throw std::invalid_argument(a + ": " + v + " is not a number in 0..3600");
        if (a == "--grace-s") ro.grace_s = x;
        else if (a == "--chunk-interval-s") ro.chunk_interval_s = std::max(0.005, x);
        else if (a == "--sample-timeout-periods") ro.sample_timeout_periods = std::max(1.0, x);
        else ro.realtime_priority = static_cast<int>(x);
      } else if (a == "--once") {
        once = true;
      } else {
        throw std::invalid_argument("unknown argument " + a);
      }
    } catch (const std::invalid_argument& e) {
      std::cerr << "maglev-lab rig-station: " << e.what() << "\n" << kUsage;
      return 2;
    }
  }
  std::string why;
  const auto server = parse_server(url, &why);
  if (!server) {
    std::cerr << "maglev-lab rig-station: " << why << "\n" << kUsage;
    return 2;
  }
  if (!server->tls && server->host != "127.0.0.1" && server->host != "localhost" && server->host != "::1")
    std::cerr << "maglev-lab rig-station: warning: ws:// sends the station's token and its runs in clear; use wss:// "
                 "(a TLS proxy in front of the server) beyond this machine\n";
  std::string token;
  if (!token_file.empty()) {
    std::ifstream in(token_file);
    if (!in || !std::getline(in, token)) {
      std::cerr << "maglev-lab rig-station: cannot read the token from " << token_file << "\n";
      return 2;
    }
  } else if (const char* t = std::getenv("MAGLEV_STATION_TOKEN")) {
    token = t;
  }
  while (!token.empty() && (token.back() == '\r' || token.back() == ' ')) token.pop_back();
  if (token.empty() || token.size() > 200 || token.find_first_of(" \t\r\n") != std::string::npos) {
    std::cerr << "maglev-lab rig-station: give the station's token (--token-file or MAGLEV_STATION_TOKEN)\n";
    return 2;
  }
  std::vector<rig::RigConfig> rigs;
  if (!rigs_file.empty()) {
    try {
      rigs = rig::load_rig_config(rigs_file);
    } catch (const std::exception& e) {
      std::cerr << "maglev-lab rig-station: " << e.what() << "\n";
      return 2;
    }
  }
  std::unique_ptr<server::StationRunner> runner;
  try {
    runner = std::make_unique<server::StationRunner>(std::move(rigs), ro);
  } catch (const std::exception& e) {
    std::cerr << "maglev-lab rig-station: " << e.what() << "\n";
    return 2;
  }
  server::StationHello hello;
  hello.protocol = server::kStationProtocol;
  hello.software = software_version();
  hello.rigs = runner->rig_list();
  const std::string hello_text = server::station_hello_text(hello);
  auto backoff = std::chrono::seconds(1);
  for (;;) {
    const auto started = std::chrono::steady_clock::now();
    const Ended e = run_once(*server, token, hello_text, *runner, ca_file);
    std::cerr << "maglev-lab rig-station: " << e.why << std::endl;
    if (e.refused) return 2;
    if (once) return 1;
    if (e.was_up && std::chrono::steady_clock::now() - started > std::chrono::seconds(30)) backoff = std::chrono::seconds(1);
    std::cerr << "maglev-lab rig-station: trying again in " << backoff.count() << " s" << std::endl;
    std::this_thread::sleep_for(backoff);
    backoff = std::min(backoff * 2, std::chrono::seconds(30));
  }
}

}  // namespace maglev::cli
