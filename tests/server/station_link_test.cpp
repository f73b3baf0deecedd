// The rig station's link (docs/rig-station.md, issue 18 item 1): `maglev-lab rig-station` keeps
// one outbound WebSocket to the server, signs in with its token, says hello, and is shown online
// with its versions, rigs and round-trip time, then offline with why once it is gone. Forged,
// revoked and browser requests are refused at the upgrade; a station of another protocol is told
// both versions. Over loopback, the station as the real binary.
#include "lab_client.h"

#include "maglev/control/version.h"
#include "maglev/server/auth.h"
#include "maglev/server/station_link.h"
#include "maglev/server/station_store.h"

#include <gtest/gtest.h>

#include <boost/asio/ssl.hpp>

#include <array>

#include <csignal>
#include <cstring>
#include <fstream>
#include <sys/wait.h>
#include <unistd.h>

using namespace lab_test;
using maglev::server::Role;

namespace {

struct StationLab {
  RunningServer s;
  HttpClient admin{s.port()};
  std::string token = "mls_" + maglev::server::new_token();
  std::int64_t id = 0;
  StationLab() {
    s.add_user("root", Role::admin, "admin-password-1");
    EXPECT_EQ(admin.login("root", "admin-password-1").status, 200);
    id = s.server().store().stations().create_station("room-1", maglev::server::token_hash(token), 0);
  }
  json station() {
    const auto r = admin.get("/api/admin/stations");
    EXPECT_EQ(r.status, 200) << r.body;
    const json all = r.js();   // (a range over r.js()["stations"] would outlive its temporary)
    for (const auto& st : all["stations"])
      if (st["id"].get<std::int64_t>() == id) return st;
    ADD_FAILURE() << "no station " << id << " in " << r.body;
    return json::object();
  }
  // Polls until pred(station json) or the timeout; returns the last json.
  template <class P>
  json until(P pred, double timeout_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    json st = station();
    while (!pred(st) && std::chrono::steady_clock::now() < end) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      st = station();
    }
    return st;
  }
};

// A hello of this protocol.
std::string hello_text() {
  return json{{"type", "hello"}, {"protocol", maglev::server::kStationProtocol}, {"software", "0.1.0"}}.dump();
}

// A WebSocket to the station link with the given Authorization (and Origin) header.
struct RawLink {
  net::io_context io;
  beast::websocket::stream<beast::tcp_stream> ws{io};
  beast::websocket::response_type res;
  beast::error_code ec;
  RawLink(unsigned short port, const std::string& authorization, const std::string& origin = "") {
    beast::get_lowest_layer(ws).connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
    ws.set_option(beast::websocket::stream_base::decorator([=](beast::websocket::request_type& req) {
      if (!authorization.empty()) req.set(http::field::authorization, authorization);
      if (!origin.empty()) req.set(http::field::origin, origin);
    }));
    ws.handshake(res, "127.0.0.1", maglev::server::kStationLinkPath, ec);
  }
  // Sends a text and reads one answer ("" when the link closes first, or after 10 s).
  std::string say(const std::string& text) {
    ws.write(net::buffer(text));
    return next();
  }
  std::string next(double timeout_s = 10) {
    beast::flat_buffer b;
    std::string out;
    ws.async_read(b, [&](beast::error_code e, std::size_t) {
      if (!e) out = beast::buffers_to_string(b.data());
    });
    io.restart();
    io.run_for(std::chrono::milliseconds(static_cast<long>(timeout_s * 1000)));
    return out;
  }
};

// A TLS front for the test, as a department's proxy: TLS on a loopback port with the given
// certificate, each connection joined to the lab server's plain port.
class TlsFront {
 public:
  TlsFront(unsigned short target, const std::string& cert, const std::string& key)
      : ctx_(net::ssl::context::tls_server), acceptor_(io_, tcp::endpoint(net::ip::make_address("127.0.0.1"), 0)), target_(target) {
    ctx_.use_certificate_chain_file(cert);
    ctx_.use_private_key_file(key, net::ssl::context::pem);
    accept();
    thread_ = std::thread([this] { io_.run(); });
  }
  ~TlsFront() {
    io_.stop();
    thread_.join();
  }
  unsigned short port() const { return acceptor_.local_endpoint().port(); }

 private:
  struct Conn : std::enable_shared_from_this<Conn> {
    net::ssl::stream<tcp::socket> tls;
    tcp::socket plain;
    std::array<char, 16384> a{}, b{};
    Conn(tcp::socket s, net::ssl::context& ctx) : tls(std::move(s), ctx), plain(tls.get_executor()) {}
    void close() {
      beast::error_code ec;
      tls.lowest_layer().close(ec);
      plain.close(ec);
    }
    void up() {   // station -> server
      tls.async_read_some(net::buffer(a), [self = shared_from_this()](beast::error_code ec, std::size_t n) {
        if (ec) return self->close();
        net::async_write(self->plain, net::buffer(self->a, n), [self](beast::error_code e, std::size_t) {
          if (e) return self->close();
          self->up();
        });
      });
    }
    void down() {   // server -> station
      plain.async_read_some(net::buffer(b), [self = shared_from_this()](beast::error_code ec, std::size_t n) {
        if (ec) return self->close();
        net::async_write(self->tls, net::buffer(self->b, n), [self](beast::error_code e, std::size_t) {
          if (e) return self->close();
          self->down();
        });
      });
    }
  };
  void accept() {
    acceptor_.async_accept([this](beast::error_code ec, tcp::socket s) {
      if (ec) return;
      auto c = std::make_shared<Conn>(std::move(s), ctx_);
      c->tls.async_handshake(net::ssl::stream_base::server, [this, c](beast::error_code e) {
        if (e) return c->close();   // the station refused our certificate
        c->plain.async_connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), target_), [c](beast::error_code e2) {
          if (e2) return c->close();
          c->up();
          c->down();
        });
      });
      accept();
    });
  }
  net::io_context io_;
  net::ssl::context ctx_;
  tcp::acceptor acceptor_;
  unsigned short target_;
  std::thread thread_;
};

// A station process with these arguments after `rig-station`, its output in `log`; killed with the
// object.
struct StationChild {
  pid_t pid = -1;
  StationChild(const std::vector<std::string>& args, const std::string& log) {
    pid = fork();
    if (pid == 0) {
      FILE* f = std::fopen(log.c_str(), "w");
      if (f) {
        dup2(fileno(f), 1);
        dup2(fileno(f), 2);
      }
      std::vector<char*> argv{const_cast<char*>(MAGLEV_LAB_BIN), const_cast<char*>("rig-station")};
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(MAGLEV_LAB_BIN, argv.data());
      _exit(127);
    }
  }
  // Its exit status once it has ended (within timeout_s), else -1.
  int wait(double timeout_s) {
    for (int i = 0; i < static_cast<int>(timeout_s * 100); ++i) {
      int status = 0;
      if (waitpid(pid, &status, WNOHANG) == pid) {
        pid = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return -1;
  }
  ~StationChild() {
    if (pid > 0 && kill(pid, SIGKILL) == 0) waitpid(pid, nullptr, 0);
  }
};

std::string read_file(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace

TEST(StationLink, ARigStationConnectsIsShownOnlineWithItsRoundTripAndOfflineWhenGone) {
  StationLab lab;
  EXPECT_EQ(lab.station()["state"], "never_connected");
  char tmpl[] = "/tmp/maglev-station-test-XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  { std::ofstream(dir + "/token") << lab.token << "\n"; }
  { std::ofstream(dir + "/rigs.json") << R"({"rigs": [{"id": "cauca-1", "device": "/dev/ttyUSB7", "preset": "cauca-lowcost"}]})"; }
  const std::string server = "ws://127.0.0.1:" + std::to_string(lab.s.port());
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  struct Reaper {   // the station goes with the test, however the test ends
    pid_t pid;
    ~Reaper() {
      if (pid > 0 && kill(pid, SIGKILL) == 0) waitpid(pid, nullptr, 0);
    }
  } reaper{pid};
  if (pid == 0) {
    FILE* log = std::fopen((dir + "/station.log").c_str(), "w");   // not the test's own output
    if (log) {
      dup2(fileno(log), 1);
      dup2(fileno(log), 2);
    }
    execl(MAGLEV_LAB_BIN, MAGLEV_LAB_BIN, "rig-station", "--server", server.c_str(), "--token-file", (dir + "/token").c_str(),
          "--rigs", (dir + "/rigs.json").c_str(), "--spool", (dir + "/spool.sqlite").c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  // online with its versions and rigs; the round trip once the first ping (5 s) came back
  json st = lab.until([](const json& j) { return j.is_object() && j["state"] == "online" && !j["rtt_ms"].is_null(); }, 20);
  ASSERT_TRUE(st.is_object());
  EXPECT_EQ(st["state"], "online") << st.dump();
  EXPECT_EQ(st["protocol"], maglev::server::kStationProtocol);
  EXPECT_EQ(st["software"], maglev::software_version());
  EXPECT_EQ(st["rigs"], json::parse(R"([{"id": "cauca-1", "preset": "cauca-lowcost"}])"));
  ASSERT_TRUE(st["rtt_ms"].is_number()) << st.dump();
  EXPECT_GE(st["rtt_ms"].get<double>(), 0.0);
  EXPECT_LT(st["rtt_ms"].get<double>(), 5000.0);
  EXPECT_TRUE(st["last_seen_at_ms"].is_number());
  // the station's machine dies: offline, with why
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  reaper.pid = 0;
  st = lab.until([](const json& j) { return j.is_object() && j["state"] == "offline"; }, 30);
  EXPECT_EQ(st["state"], "offline") << st.dump();
  EXPECT_TRUE(st["reason"].is_string()) << st.dump();
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

TEST(StationLink, ForgedRevokedAndBrowserRequestsAreRefusedAtTheUpgrade) {
  StationLab lab;
  EXPECT_EQ(RawLink(lab.s.port(), "").res.result_int(), 401u);
  EXPECT_EQ(RawLink(lab.s.port(), "Bearer mls_forged").res.result_int(), 401u);
  EXPECT_EQ(RawLink(lab.s.port(), "Bearer " + lab.token, "http://127.0.0.1").res.result_int(), 403u) << "not for pages";
  RawLink ok(lab.s.port(), "Bearer " + lab.token);
  EXPECT_FALSE(ok.ec) << ok.ec.message();
  ASSERT_TRUE(lab.s.server().store().stations().revoke_station(lab.id, 1));
  RawLink revoked(lab.s.port(), "Bearer " + lab.token);
  EXPECT_EQ(revoked.res.result_int(), 401u);
  EXPECT_NE(revoked.res.body().find("revoked"), std::string::npos) << revoked.res.body();
}

TEST(StationLink, AStationOfAnotherProtocolOrABadHelloIsToldWhy) {
  StationLab lab;
  {
    RawLink link(lab.s.port(), "Bearer " + lab.token);
    ASSERT_FALSE(link.ec) << link.ec.message();
    const auto answer = json::parse(link.say(R"({"type": "hello", "protocol": 99, "software": "9.9.9", "rigs": []})"), nullptr, false);
    ASSERT_TRUE(answer.is_object());
    EXPECT_EQ(answer["type"], "refused");
    const std::string why = answer["error"];
    EXPECT_NE(why.find("protocol 99 (maglev-lab 9.9.9)"), std::string::npos) << why;
    EXPECT_NE(why.find("protocol " + std::to_string(maglev::server::kStationProtocol) + " (maglev-lab " +
                       maglev::software_version() + ")"),
              std::string::npos)
        << why;
  }
  {
    RawLink link(lab.s.port(), "Bearer " + lab.token);
    const auto answer = json::parse(link.say(R"({"type": "hello", "protocol": 1, "software": ""})"), nullptr, false);
    ASSERT_TRUE(answer.is_object());
    EXPECT_EQ(answer["type"], "refused");
    EXPECT_NE(answer["error"].get<std::string>().find("software"), std::string::npos) << answer.dump();
  }
  EXPECT_EQ(lab.station()["state"], "never_connected") << "a refused hello is no link";
  {
    RawLink link(lab.s.port(), "Bearer " + lab.token);
    const auto answer = json::parse(link.say(hello_text()), nullptr, false);
    EXPECT_EQ(answer["type"], "welcome") << answer.dump();
    EXPECT_EQ(lab.until([](const json& j) { return j["state"] == "online"; }, 5)["state"], "online");
  }
  EXPECT_EQ(lab.until([](const json& j) { return j["state"] == "offline"; }, 10)["state"], "offline") << "closed: offline";
}

// One link per station: a second one replaces the first (closed, told why), revoking ends the
// link at once, and a hello whose type is not a text is refused (it once stopped the server).
TEST(StationLink, OneLinkPerStationRevokingEndsItAndOddHellosAreRefused) {
  StationLab lab;
  const std::string hello = hello_text();
  {
    RawLink odd(lab.s.port(), "Bearer " + lab.token);
    const auto answer = json::parse(odd.say(R"({"type": 1, "protocol": 1, "software": "x"})"), nullptr, false);
    ASSERT_TRUE(answer.is_object());
    EXPECT_EQ(answer["type"], "refused");
  }
  RawLink first(lab.s.port(), "Bearer " + lab.token);
  EXPECT_EQ(json::parse(first.say(hello))["type"], "welcome");
  RawLink second(lab.s.port(), "Bearer " + lab.token);
  EXPECT_EQ(json::parse(second.say(hello))["type"], "welcome");
  const auto told = json::parse(first.next(), nullptr, false);
  ASSERT_TRUE(told.is_object()) << "the first link is told";
  EXPECT_EQ(told["type"], "refused");
  EXPECT_NE(told["error"].get<std::string>().find("replaced"), std::string::npos) << told.dump();
  EXPECT_EQ(lab.station()["state"], "online") << "the newer link stands";
  // revoked through the API while online: the link ends now, the station is told
  const auto r = lab.admin.del("/api/admin/stations/" + std::to_string(lab.id));
  ASSERT_EQ(r.status, 200) << r.body;
  const auto end = json::parse(second.next(), nullptr, false);
  ASSERT_TRUE(end.is_object());
  EXPECT_NE(end["error"].get<std::string>().find("revoked"), std::string::npos) << end.dump();
  EXPECT_EQ(lab.station()["state"], "revoked");
}

TEST(StationHello, EveryFieldIsChecked) {
  using maglev::server::parse_station_hello;
  EXPECT_NO_THROW(parse_station_hello(R"({"type":"hello","protocol":1,"software":"0.1.0","rigs":[{"id":"a","preset":"ecp-730"}]})"));
  for (const char* bad : {"", "[]", R"({"type":"hi","protocol":1,"software":"x"})", R"({"type":"hello","protocol":"1","software":"x"})",
                          R"({"type":"hello","protocol":1})", R"({"type":"hello","protocol":1,"software":"x","rigs":{}})",
                          R"({"type":"hello","protocol":1,"software":"x","rigs":[{"id":"a"}]})"})
    EXPECT_THROW(parse_station_hello(bad), std::invalid_argument) << bad;
  try {
    parse_station_hello(R"({"type":"hello","protocol":1,"software":"x","rigs":[{"id":"a","preset":7}]})");
    ADD_FAILURE();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("rigs[0].preset"), std::string::npos) << e.what();
  }
}

// What a station sends after its hello is parsed and bounded before anything reads it: deep
// nesting, a chunk whose data is not count x columns values, an unknown outcome, a rig id a rig
// file would refuse, and numbers out of range are refused naming the field.
TEST(StationLink, AStationsMessagesAreParsedAndBounded) {
  using maglev::server::parse_station_message;
  using maglev::server::StationMessage;
  const auto chunk = parse_station_message(
      R"({"type":"chunk","seq":3,"run":1,"first":0,"count":1,"columns":2,"data":"AAAAAAAA8D8AAAAAAAAAQA=="})");
  EXPECT_EQ(chunk.type, StationMessage::Type::chunk);
  ASSERT_EQ(chunk.data.size(), 16u);
  double v[2];
  std::memcpy(v, chunk.data.data(), 16);
  EXPECT_EQ(v[0], 1.0);
  EXPECT_EQ(v[1], 2.0);
  auto refused = [](const std::string& text, const std::string& names) {
    try {
      parse_station_message(text);
      ADD_FAILURE() << "accepted: " << text.substr(0, 200);
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(names), std::string::npos) << e.what();
    }
  };
  refused(std::string(100000, '[') + std::string(100000, ']'), "not JSON the server reads");
  refused(R"({"type":"chunk","seq":3,"run":1,"first":0,"count":2,"columns":2,"data":"AAAAAAAA8D8AAAAAAAAAQA=="})", "data:");
  refused(R"({"type":"chunk","seq":3,"run":1,"first":0,"count":1001,"columns":2,"data":""})", "count:");
  refused(R"({"type":"ended","seq":3,"run":1,"outcome":"exploded","samples":0})", "outcome:");
  refused(R"({"type":"ended","seq":3,"run":1,"outcome":"fault","samples":0,"metrics":{"x":"y"}})", "metrics.x");
  refused(R"({"type":"started","seq":0,"run":1,"sample":0})", "seq:");
  refused(R"({"type":"rigs","rigs":[{"id":"a b","preset":"cauca-lowcost","state":"online"}]})", "id:");
  refused(R"({"type":"rigs","rigs":[{"id":"a","preset":"cauca-lowcost","state":"melting"}]})", "state:");
  refused(R"({"type":"launch","seq":1,"run":1})", "type:");
}

// wss:// (issue 18 item 1: TLS in production): the station verifies the server's certificate
// against --ca-file (a department's own CA; the system's CAs by default) and the host name, then
// signs in as over ws://. A certificate of another CA is refused by the station before it sends
// its token.
TEST(StationLink, OverWssTheStationVerifiesTheServersCertificate) {
  StationLab lab;
  char tmpl[] = "/tmp/maglev-station-tls-XXXXXX";
  const std::string dir = mkdtemp(tmpl);
  int status = 0;
  const std::string out = run_command(
      "(cd " + dir + " && openssl req -x509 -newkey rsa:2048 -nodes -keyout ca.key -out ca.pem -days 2 -subj '/CN=maglev test CA'" +
          " && openssl req -x509 -newkey rsa:2048 -nodes -keyout other.key -out other.pem -days 2 -subj '/CN=another CA'" +
          " && openssl req -newkey rsa:2048 -nodes -keyout server.key -out server.csr -subj '/CN=localhost'" +
          " && printf 'subjectAltName=DNS:localhost\\n' > ext.cnf" +
          " && openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out server.pem -days 2 -extfile ext.cnf)",
      &status);
  ASSERT_EQ(status, 0) << out;
  { std::ofstream(dir + "/token") << lab.token << "\n"; }
  TlsFront front(lab.s.port(), dir + "/server.pem", dir + "/server.key");
  const std::string url = "wss://localhost:" + std::to_string(front.port());
  {
    // a certificate of another CA: refused by the station, which never signs in
    StationChild wrong({"--server", url, "--token-file", dir + "/token", "--ca-file", dir + "/other.pem", "--spool",
                        dir + "/spool-1.sqlite", "--once"},
                       dir + "/wrong.log");
    EXPECT_EQ(wrong.wait(20), 1) << read_file(dir + "/wrong.log");
    EXPECT_NE(read_file(dir + "/wrong.log").find("certificate verify failed"), std::string::npos) << read_file(dir + "/wrong.log");
    EXPECT_EQ(lab.station()["state"], "never_connected");
  }
  StationChild right({"--server", url, "--token-file", dir + "/token", "--ca-file", dir + "/ca.pem", "--spool",
                      dir + "/spool-2.sqlite"},
                     dir + "/right.log");
  const json st = lab.until([](const json& j) { return j.is_object() && j["state"] == "online"; }, 20);
  EXPECT_EQ(st["state"], "online") << st.dump() << read_file(dir + "/right.log");
  EXPECT_EQ(st["protocol"], maglev::server::kStationProtocol);
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

// The station parses the experiment again with its own code: a station of another software
// version than the server's (same protocol) is online, but its rigs take no session, saying why
// with both versions.
TEST(StationLink, TheRigsOfAStationOfAnotherSoftwareVersionTakeNoSession) {
  StationLab lab;
  RawLink link(lab.s.port(), "Bearer " + lab.token);
  ASSERT_FALSE(link.ec) << link.ec.message();
  const json hello = {{"type", "hello"}, {"protocol", maglev::server::kStationProtocol}, {"software", "9.9.9"},
                      {"rigs", {{{"id", "cauca-1"}, {"preset", "cauca-lowcost"}}}}};
  const auto answer = json::parse(link.say(hello.dump()), nullptr, false);
  ASSERT_EQ(answer.value("type", ""), "welcome") << answer.dump();
  link.ws.write(net::buffer(json{{"type", "rigs"},
                                 {"rigs", {{{"id", "cauca-1"}, {"preset", "cauca-lowcost"}, {"state", "online"}, {"reason", ""},
                                            {"firmware", "1.0.0"}, {"sample_time_s", 0.001}, {"command_min", 0.0},
                                            {"command_max", 1.0}}}}}
                                .dump()));
  json rig;
  for (int i = 0; i < 100; ++i) {
    const json all = lab.admin.get("/api/rigs").js();
    for (const auto& r : all["rigs"])
      if (r["id"] == "cauca-1@room-1") rig = r;
    if (rig.is_object() && rig.value("reason", "").find("9.9.9") != std::string::npos) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_TRUE(rig.is_object());
  EXPECT_EQ(rig["state"], "offline") << rig.dump();
  EXPECT_NE(rig["reason"].get<std::string>().find(maglev::software_version()), std::string::npos) << rig.dump();
  EXPECT_NE(rig["reason"].get<std::string>().find("9.9.9"), std::string::npos) << rig.dump();
}
