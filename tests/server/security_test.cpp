// Hardening (docs/security.md): what a curious class does to a lab server, tried over loopback
// with plain HTTP clients. Each crash of the issue is sent as it was found and answered with a
// 4xx while the server keeps serving; every resource has a limit with a clear refusal; sign-in
// and cookies follow OWASP's authentication and CSRF cheat sheets. A second loopback address
// (127.0.0.2, 127.0.0.3) stands in for a second client machine.
#include "lab_client.h"
#include "resident_memory.h"

#include "maglev/server/api.h"
#include "maglev/server/auth.h"
#include "maglev/server/client_address.h"
#include "maglev/server/course_store.h"

#include <gtest/gtest.h>

#include <fstream>
#include <future>
#include <sstream>

using namespace lab_test;
using maglev::server::Role;

namespace {

json example(const std::string& name, double duration_s) {
  std::ifstream in(std::string(MAGLEV_SOURCE_DIR) + "/examples/" + name);
  json doc = json::parse(in);
  doc["duration_s"] = duration_s;
  return doc;
}

std::string head(const std::string& method, const std::string& target, const std::string& extra = "") {
  return method + " " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\n" + extra;
}

// A JSON POST as a raw request, with the session cookie.
std::string raw_post(const std::string& target, const std::string& body, const std::string& cookie,
                     const std::string& type = "application/json") {
  return head("POST", target, "Cookie: " + cookie + "\r\nContent-Type: " + type + "\r\nContent-Length: " +
                                  std::to_string(body.size()) + "\r\n\r\n") + body;
}

// AddressSanitizer keeps freed memory in quarantine (256 MiB by default), so the resident size
// of a sanitizer build grows with every allocation, freed or not: the memory bounds are checked
// in the release tree only (kResidentSizeMeaningful, resident_memory.h).

long metric(HttpClient& c, const std::string& name) {
  const std::string text = c.get("/metrics").body;
  const auto at = text.find("\n" + name + " ");
  if (at == std::string::npos) return -1;
  return std::stol(text.substr(at + name.size() + 2));
}

class Hardened : public ::testing::Test {
 protected:
  void start(maglev::server::ServerOptions o = {}, bool minimal_hashing = true) {
    server = std::make_unique<RunningServer>(o, minimal_hashing);
    server->add_user("ana", Role::student, "ana-password");
    server->add_user("ben", Role::student, "ben-password");
    server->add_user("prof", Role::instructor, "prof-password");
  }
  void SetUp() override { start(); }
  HttpClient signed_in(const std::string& user, const std::string& source = "") {
    HttpClient c(server->port(), source);
    EXPECT_EQ(c.login(user, user + "-password").status, 200);
    return c;
  }
  void expect_serving() {
    HttpClient c(server->port());
    EXPECT_EQ(c.get("/healthz").status, 200);
  }
  std::unique_ptr<RunningServer> server;
};

}  // namespace

// ---------------------------------------------------------------- every request gets an answer

TEST_F(Hardened, TheIssuesCrashesAreFourHundredsAndTheServerKeepsServing) {
  HttpClient anon(server->port());
  HttpClient ana = signed_in("ana");
  // GET /%FF: the 404's text held the decoded path, which is not UTF-8
  auto r = anon.raw(head("GET", "/%FF") + "\r\n");
  EXPECT_EQ(r.status, 400) << r.body;
  EXPECT_NE(r.body.find("not valid UTF-8"), std::string::npos) << r.body;
  EXPECT_EQ(anon.raw(head("GET", "/api/%C0%AF") + "\r\n").status, 400);
  EXPECT_EQ(anon.raw(head("GET", "/api/runs?preset=%FF") + "\r\n").status, 400);
  EXPECT_EQ(ana.get("/api/runs?preset=%FF").status, 400);
  // invalid UTF-8 inside a string of the body
  r = ana.raw(raw_post("/api/sessions", "{\"plant\": {\"preset\": \"\xff\xfe\"}}", ana.cookie));
  EXPECT_EQ(r.status, 400) << r.body;
  EXPECT_NE(r.body.find("not valid UTF-8 at byte"), std::string::npos) << r.body;
  EXPECT_EQ(r.body.find('\xff'), std::string::npos);
  // 100,000 nested arrays (200 KB, under the body limit)
  r = ana.raw(raw_post("/api/sessions", std::string(100000, '[') + std::string(100000, ']'), ana.cookie));
  EXPECT_EQ(r.status, 400);
  EXPECT_NE(r.body.find("nesting deeper than 64 levels"), std::string::npos) << r.body;
  // a number beyond a double
  r = ana.post("/api/sessions", std::string(R"({"duration_s": 1e999999})"));
  EXPECT_EQ(r.status, 400) << r.body;
  EXPECT_NE(r.body.find("outside the range of a double"), std::string::npos) << r.body;
  // 20 KB request target: 414; 20 KB of headers: 431
  r = anon.raw(head("GET", "/" + std::string(20000, 'a')) + "\r\n");
  EXPECT_EQ(r.status, 414) << r.body;
  r = anon.raw(head("GET", "/healthz", "X-Big: " + std::string(20000, 'b') + "\r\n") + "\r\n");
  EXPECT_EQ(r.status, 431) << r.body;
  r = anon.raw(head("GET", "/api/" + std::string(9000, 'c')) + "\r\n");
  EXPECT_EQ(r.status, 414) << "a target over max_target_bytes within the header limit";
  // not HTTP at all
  r = anon.raw("\x16\x03\x01\x02\x00 hello\r\n\r\n");
  EXPECT_EQ(r.status, 400) << r.body;
  expect_serving();
  EXPECT_EQ(ana.get("/api/me").status, 200);
}

TEST_F(Hardened, ErrorAnswersEchoOnlyAShortPrefixOfWhatTheyRefuse) {
  HttpClient ana = signed_in("ana");
  json doc = example("cauca_pd_table4.json", 1.0);
  doc["plant"]["preset"] = std::string(200000, 'p');
  doc[std::string(50000, 'k')] = 1;
  auto r = ana.post("/api/sessions", doc);
  EXPECT_EQ(r.status, 400);
  EXPECT_LT(r.body.size(), 4000u) << r.body.substr(0, 400);
  json many = json::object();
  for (int i = 0; i < 5000; ++i) many["unknown_" + std::to_string(i)] = i;
  r = ana.post("/api/sessions", many);
  EXPECT_EQ(r.status, 400);
  EXPECT_LE(r.js()["issues"].size(), 51u);
  r = ana.get("/api/runs?" + std::string(3000, 'q') + "=1");
  EXPECT_EQ(r.status, 400);
  EXPECT_LT(r.body.size(), 800u);
  r = ana.post("/api/courses/join", json{{"join_code", std::string(100000, 'Z')}});
  EXPECT_LT(r.body.size(), 800u) << r.body.substr(0, 300);
}

TEST_F(Hardened, OddMethodsShareOneMetricsLabel) {
  HttpClient anon(server->port());
  for (int i = 0; i < 300; ++i) anon.raw(head("M" + std::to_string(i), "/api/x" + std::to_string(i)) + "\r\n");
  const std::string metrics = anon.get("/metrics").body;
  EXPECT_EQ(metrics.find("method=\"M1\""), std::string::npos);
  EXPECT_NE(metrics.find("method=\"other\""), std::string::npos);
  EXPECT_EQ(metrics.find("/api/x1"), std::string::npos) << "nor does each unknown path get a label";
  EXPECT_LT(metrics.size(), 40000u);
}

// ---------------------------------------------------------------- bounded resources

TEST_F(Hardened, RunsArePlannedAgainstTheSampleLimitBeforeAnythingIsReserved) {
  HttpClient ana = signed_in("ana");
  json doc = example("quanser_cori_steps.json", 600.0);
  doc["sample_time_s"] = 1e-5;   // 60 million samples
  auto r = ana.post("/api/sessions", doc);
  EXPECT_EQ(r.status, 413) << r.body;
  EXPECT_NE(r.body.find("max_samples_per_run"), std::string::npos) << r.body;
  EXPECT_NE(r.body.find("60000000"), std::string::npos) << r.body;
  EXPECT_EQ(server->server().app().sessions().trace_budget().used(), 0);
  // a run the limit allows is admitted, and its trace is counted against the live budget
  doc["duration_s"] = 2.0;
  doc["sample_time_s"] = 0.001;
  r = ana.post("/api/sessions", doc);
  ASSERT_EQ(r.status, 201) << r.body;
  EXPECT_GT(server->server().app().sessions().trace_budget().used(), 2000 * 8 * 6);
}

TEST_F(Hardened, LiveTraceMemoryHasABudgetAndEndedSessionsGiveTheirsBack) {
  const json doc = example("cauca_pd_table4.json", 10.0);
  // what one such session reserves, on a server without a tight budget
  std::int64_t one = 0;
  {
    HttpClient ana = signed_in("ana");
    ASSERT_EQ(ana.post("/api/sessions", doc).status, 201);
    one = server->server().app().sessions().trace_budget().used();
    ASSERT_GT(one, 10000 * 6 * 8);
  }
  maglev::server::ServerOptions o;
  o.max_live_trace_bytes = one * 5 / 2;   // room for two
  o.max_sessions_per_user = 10;
  start(o);
  HttpClient ana = signed_in("ana");
  std::vector<std::string> ids;
  int status = 0;
  std::string refusal;
  for (int i = 0; i < 5; ++i) {
    auto r = ana.post("/api/sessions", doc);
    status = r.status;
    if (r.status != 201) {
      refusal = r.body;
      EXPECT_EQ(r.headers["Retry-After"], "30");
      break;
    }
    ids.push_back(r.js()["id"]);
  }
  EXPECT_EQ(status, 429);
  EXPECT_EQ(ids.size(), 2u);
  EXPECT_NE(refusal.find("max_live_trace_bytes"), std::string::npos) << refusal;
  // a stopped session gives its trace memory back at once
  EXPECT_EQ(ana.post("/api/sessions/" + ids[0] + "/stop").status, 200);
  EXPECT_EQ(ana.post("/api/sessions", doc).status, 201);
}

TEST_F(Hardened, EachUserHasAStorageQuota) {
  const json doc = example("cauca_pd_table4.json", 3.0);
  // what one such run stores
  std::int64_t one = 0;
  {
    HttpClient ana = signed_in("ana");
    auto r = ana.post("/api/sessions", json{{"experiment", doc}, {"start", true}});
    ASSERT_EQ(r.status, 201);
    const std::string run = "/api/runs/" + std::to_string(r.js()["run_id"].get<long>());
    for (int i = 0; i < 200 && ana.get(run).js()["outcome"] == "running"; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    one = server->server().store().stored_bytes(server->server().store().find_user("ana")->id);
    ASSERT_GT(one, 3000 * 6 * 8);
  }
  maglev::server::ServerOptions o;
  o.max_user_storage_bytes = one * 5 / 2;   // room for two
  start(o);
  HttpClient ana = signed_in("ana");
  HttpClient ben = signed_in("ben");
  std::vector<long> runs;
  auto r = ana.post("/api/sessions", json{{"experiment", doc}, {"start", true}});
  ASSERT_EQ(r.status, 201) << r.body;
  runs.push_back(r.js()["run_id"]);
  r = ana.post("/api/sessions", json{{"experiment", doc}, {"start", true}});
  ASSERT_EQ(r.status, 201) << r.body;
  runs.push_back(r.js()["run_id"]);
  r = ana.post("/api/sessions", json{{"experiment", doc}, {"start", true}});
  EXPECT_EQ(r.status, 413) << r.body;
  EXPECT_NE(r.body.find("max_user_storage_bytes"), std::string::npos) << r.body;
  EXPECT_EQ(ben.post("/api/sessions", doc).status, 201) << "another user's quota is their own";
  // once the runs are stored, deleting one makes room again
  for (int i = 0; i < 200 && ana.get("/api/runs/" + std::to_string(runs[0])).js()["outcome"] == "running"; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  for (int i = 0; i < 200 && ana.get("/api/runs/" + std::to_string(runs[1])).js()["outcome"] == "running"; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(ana.del("/api/runs/" + std::to_string(runs[0])).status, 200);
  EXPECT_EQ(ana.post("/api/sessions", doc).status, 201);
}

TEST_F(Hardened, APingingViewerThatNeverReadsGetsNoMoreThanItsQueue) {
  HttpClient ana = signed_in("ana");
  auto r = ana.post("/api/sessions", example("cauca_pd_table4.json", 30.0));
  ASSERT_EQ(r.status, 201);
  Viewer v(server->port(), r.js()["id"], ana.cookie, "", 4096);
  ASSERT_FALSE(v.handshake_error());
  const long before_kib = resident_kib();
  for (int i = 0; i < 200000; ++i)
    if (v.send_text("ping")) break;
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const long grown_kib = resident_kib() - before_kib;
  std::printf("200000 pings unread: the process grew by %ld KiB\n", grown_kib);
  if (kResidentSizeMeaningful) {
    EXPECT_LT(grown_kib, 16 * 1024) << "pongs must count against the viewer's queue";
  }
  // The pongs beyond the queue were dropped, not queued. How many pings reach the server before
  // the client's write fails depends on its speed (under the sanitizers on a loaded 2-core
  // machine some 10,000 of the 200,000): wait for it to work through them, then at least 5,000
  // pongs must have been dropped (the viewer's queue holds 64).
  for (int i = 0; i < 200 && metric(ana, "maglev_ws_messages_dropped_total") <= 10000; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_GT(metric(ana, "maglev_ws_messages_dropped_total"), 5000);
  expect_serving();
}

TEST_F(Hardened, ExportsStreamInChunksWithFlatMemoryAndOtherRequestsGoOn) {
  // A long stored run written straight into the store: 600,000 samples (600 s at 1 kHz).
  auto& store = server->server().store();
  const auto owner = store.find_user("ana")->id;
  maglev::server::RunStart rs;
  rs.owner_id = owner;
  rs.document = example("cauca_pd_table4.json", 600.0);
  rs.preset = "cauca-lowcost";
  rs.controller_type = "pd";
  rs.rig = "sim:cauca-lowcost";
  rs.sample_time_s = 0.001;
  rs.samples_planned = 600000;
  rs.columns = {"t_s", "reference_m", "gap_m", "measured_gap_m", "command", "saturated", "velocity_m_per_s",
                "coil_current_A"};
  rs.software_version = "test";
  const auto run_id = store.create_run(rs);
  for (int c = 0; c < 120; ++c) {
    maglev::server::TraceChunk chunk;
    chunk.first_sample = c * 5000;
    chunk.sample_count = 5000;
    chunk.data.resize(5000 * 8 * 8);
    for (size_t i = 0; i < 5000 * 8; ++i) {
      const double x = static_cast<double>(c * 5000 * 8 + static_cast<int>(i)) * 1e-3;
      std::memcpy(chunk.data.data() + i * 8, &x, 8);
    }
    store.append_trace_chunk(run_id, chunk);
  }
  HttpClient ana = signed_in("ana");
  const long before_kib = resident_kib();
  // read the CSV as it comes, counting lines, keeping nothing
  net::io_context ioc;
  beast::tcp_stream stream(ioc);
  stream.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), server->port()));
  http::request<http::empty_body> req{http::verb::get, "/api/runs/" + std::to_string(run_id) + "/trace.csv", 11};
  req.set(http::field::host, "127.0.0.1");
  req.set(http::field::cookie, ana.cookie);
  http::write(stream, req);
  beast::flat_buffer buf;
  http::response_parser<http::buffer_body> p;
  p.body_limit(boost::none);
  http::read_header(stream, buf, p);
  EXPECT_EQ(p.get().result_int(), 200u);
  EXPECT_EQ(p.get()[http::field::transfer_encoding], "chunked");
  std::array<char, 65536> piece{};
  std::size_t bytes = 0, lines = 0;
  long peak_kib = 0;
  std::string last_line, partial;
  double me_worst_s = 0;
  while (!p.is_done()) {
    p.get().body().data = piece.data();
    p.get().body().size = piece.size();
    beast::error_code ec;
    http::read(stream, buf, p, ec);
    if (ec == http::error::need_buffer) ec = {};
    ASSERT_FALSE(ec) << ec.message();
    const std::size_t n = piece.size() - p.get().body().size;
    bytes += n;
    for (std::size_t i = 0; i < n; ++i) {
      if (piece[i] == '\n') {
        ++lines;
        last_line = partial;
        partial.clear();
      } else if (partial.size() < 400) {
        partial += piece[i];
      }
    }
    if (lines % 100000 < 200) {
      peak_kib = std::max(peak_kib, resident_kib() - before_kib);
      const auto t0 = std::chrono::steady_clock::now();
      EXPECT_EQ(ana.get("/api/me").status, 200);
      me_worst_s = std::max(me_worst_s, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
  }
  std::printf("trace.csv of 600,000 samples: %zu bytes, %zu lines, process grew at most %ld KiB, /api/me at worst %.3f s\n",
              bytes, lines, peak_kib, me_worst_s);
  EXPECT_EQ(lines, 600001u);
  EXPECT_GT(bytes, 50u << 20);
  if (kResidentSizeMeaningful) {
    EXPECT_LT(peak_kib, 48 * 1024) << "an export's memory must not grow with its length";
  }
  EXPECT_LT(me_worst_s, 2.0);
  // the last row is the last sample, exactly
  const double last = static_cast<double>(600000 * 8 - 1) * 1e-3;
  char expect[32];
  std::snprintf(expect, sizeof expect, "%.17g", last);
  EXPECT_EQ(last_line.substr(last_line.rfind(',') + 1), expect);
  // the JSON export streams too and parses into the same columns
  auto j = ana.get("/api/runs/" + std::to_string(run_id) + "/trace.json");
  ASSERT_EQ(j.status, 200);
  EXPECT_EQ(j.headers["Transfer-Encoding"], "chunked");
  const json tj = j.js();
  EXPECT_EQ(tj["rows"], 600000);
  EXPECT_EQ(tj["data"]["coil_current_A"].size(), 600000u);
  EXPECT_DOUBLE_EQ(tj["data"]["coil_current_A"][599999].get<double>(), last);
  EXPECT_DOUBLE_EQ(tj["data"]["t_s"][1].get<double>(), 8 * 1e-3);
}

TEST_F(Hardened, ReplaysRunOneAtATime) {
  // A stored run of 300,000 samples (written straight into the store): each replay of it takes
  // a good part of a second, so that replays asked at once overlap.
  auto& store = server->server().store();
  maglev::server::RunStart rs;
  rs.owner_id = store.find_user("ana")->id;
  rs.document = example("cauca_pd_table4.json", 300.0);
  rs.preset = "cauca-lowcost";
  rs.controller_type = "pd";
  rs.rig = "sim:cauca-lowcost";
  rs.sample_time_s = 0.001;
  rs.samples_planned = 300000;
  rs.columns = {"t_s"};
  rs.software_version = "test";
  const auto run_id = store.create_run(rs);
  for (int c = 0; c < 30; ++c)
    store.append_trace_chunk(run_id, {c * 10000, 10000, std::vector<unsigned char>(10000 * 8, 0)});
  store.finish_run(run_id, {"completed", "", nullptr, 300000, 0, 1});
  HttpClient ana = signed_in("ana");
  // Several at once: the limit (max_concurrent_replays = 1) answers the ones past it with 429,
  // and the server goes on; whichever ran matches.
  std::vector<std::future<Reply>> replies;
  for (int i = 0; i < 6; ++i)
    replies.push_back(std::async(std::launch::async, [&] {
      HttpClient c(server->port());
      c.cookie = ana.cookie;
      return c.post("/api/runs/" + std::to_string(run_id) + "/replay");
    }));
  int ok = 0, busy = 0;
  for (auto& f : replies) {
    const Reply rep = f.get();
    if (rep.status == 200) {
      ++ok;
      EXPECT_EQ(rep.js()["matches"], false) << "its trace is not the document's";
      EXPECT_EQ(rep.js()["samples_replayed"], 300000);
    } else {
      EXPECT_EQ(rep.status, 429) << rep.body;
      EXPECT_NE(rep.body.find("max_concurrent_replays"), std::string::npos);
      ++busy;
    }
  }
  EXPECT_GE(ok, 1);
  EXPECT_GE(busy, 1) << "two handler threads took replays at once; the second must have been refused";
  std::printf("6 replays at once: %d ran, %d were told to wait\n", ok, busy);
}

// Long design views (POST /api/design over 2e5 predicted samples) take one slot at a time
// (max_concurrent_designs = 1): the ones past it are told to wait, the usual short ones are not,
// and the server answers other requests meanwhile.
TEST_F(Hardened, LongDesignViewsOneAtATimeShortOnesFree) {
  HttpClient ana = signed_in("ana");
  json doc = example("cauca_pd_table4.json", 600.0);
  doc["sample_time_s"] = 0.0003;   // 2e6 predicted samples
  std::vector<std::future<Reply>> replies;
  for (int i = 0; i < 6; ++i)
    replies.push_back(std::async(std::launch::async, [&] {
      HttpClient c(server->port());
      c.cookie = ana.cookie;
      return c.post("/api/design", json{{"experiment", doc}, {"locus", {{"points", 401}}}});
    }));
  json shortdoc = example("cauca_pd_table4.json", 3.0);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(ana.post("/api/design", json{{"experiment", shortdoc}}).status, 200);
  int ok = 0, busy = 0;
  for (auto& f : replies) {
    const Reply rep = f.get();
    if (rep.status == 200) {
      ++ok;
      EXPECT_EQ(rep.js()["prediction"]["t_s"].size(), 2001u) << "every 1000th of 2e6 samples, and the last";
    } else {
      EXPECT_EQ(rep.status, 429) << rep.body;
      EXPECT_NE(rep.body.find("max_concurrent_designs"), std::string::npos) << rep.body;
      ++busy;
    }
  }
  EXPECT_GE(ok, 1);
  EXPECT_GE(busy, 1) << "two handler threads took long design views at once";
  std::printf("6 long design views at once: %d ran, %d were told to wait\n", ok, busy);
  expect_serving();
}

// ---------------------------------------------------------------- sign-in and sessions

TEST_F(Hardened, CookieRequestsMustBeJsonAndSameOrigin) {
  HttpClient ana = signed_in("ana");
  const std::string own = "http://127.0.0.1:" + std::to_string(server->port());
  const std::string doc = example("cauca_pd_table4.json", 1.0).dump();
  // a form-like POST: refused, nothing created
  auto r = ana.request(http::verb::post, "/api/sessions", doc, {{"Content-Type", "text/plain"}, {"Origin", own}});
  EXPECT_EQ(r.status, 415) << r.body;
  r = ana.request(http::verb::post, "/api/sessions", doc, {{"Content-Type", ""}});
  EXPECT_EQ(r.status, 415) << r.body;
  r = ana.request(http::verb::post, "/api/sessions/abc/stop", "", {{"Content-Type", ""}});
  EXPECT_EQ(r.status, 415) << "a POST without a body says application/json too";
  // a foreign Origin, or a cross-site fetch
  r = ana.request(http::verb::post, "/api/sessions", doc, {{"Origin", "https://lab.evil.example"}});
  EXPECT_EQ(r.status, 403) << r.body;
  EXPECT_NE(r.body.find("cross-site"), std::string::npos);
  r = ana.request(http::verb::post, "/api/sessions", doc, {{"Sec-Fetch-Site", "same-site"}});
  EXPECT_EQ(r.status, 403) << r.body;
  r = ana.request(http::verb::delete_, "/api/runs/1", "", {{"Origin", "null"}});
  EXPECT_EQ(r.status, 403);
  EXPECT_EQ(ana.get("/api/sessions").js()["sessions"].size(), 0u) << "none of them was carried out";
  // the page's own requests, and a client that is not a browser
  EXPECT_EQ(ana.request(http::verb::post, "/api/sessions", doc, {{"Origin", own}, {"Sec-Fetch-Site", "same-origin"}}).status, 201);
  EXPECT_EQ(ana.post("/api/sessions", doc).status, 201);
  // a script with a Bearer token is not a cross-site page: no Origin or JSON rule applies
  HttpClient script(server->port());
  script.bearer = script.post("/api/tokens", json{{"username", "ben"}, {"password", "ben-password"}}).js()["token"];
  r = script.request(http::verb::post, "/api/sessions", doc, {{"Content-Type", "text/plain"}, {"Origin", "https://x.example"}});
  EXPECT_EQ(r.status, 201) << r.body;
  // sign-in is guarded the same way (login CSRF)
  HttpClient anon(server->port());
  r = anon.request(http::verb::post, "/api/login", json{{"username", "ana"}, {"password", "ana-password"}}.dump(),
                   {{"Content-Type", "application/x-www-form-urlencoded"}});
  EXPECT_EQ(r.status, 415);
}

TEST_F(Hardened, EveryPageCarriesACspWithFrameAncestorsAndAReferrerPolicy) {
  HttpClient anon(server->port());
  for (const char* target : {"/", "/api/me", "/nothing-here", "/api/nothing", "/healthz"}) {
    auto r = anon.get(target);
    const std::string csp = r.headers["Content-Security-Policy"];
    EXPECT_NE(csp.find("frame-ancestors 'none'"), std::string::npos) << target << ": " << csp;
    EXPECT_NE(csp.find("script-src 'self'"), std::string::npos) << csp;
    EXPECT_EQ(csp.find("unsafe-inline"), std::string::npos) << csp;
    EXPECT_EQ(r.headers["Referrer-Policy"], "same-origin") << target;
    EXPECT_EQ(r.headers["X-Frame-Options"], "DENY") << target;
    EXPECT_EQ(r.headers["X-Content-Type-Options"], "nosniff") << target;
  }
  auto r = anon.raw(head("GET", "/" + std::string(20000, 'a')) + "\r\n");
  EXPECT_NE(r.headers["Content-Security-Policy"].find("frame-ancestors"), std::string::npos)
      << "the network layer's own refusals too";
}

TEST_F(Hardened, AResetPasswordAndSignOutEverywhereEndEveryCookieAndToken) {
  HttpClient browser = signed_in("ana");
  HttpClient laptop = signed_in("ana");
  HttpClient script(server->port());
  script.cookie = browser.cookie;
  script.bearer = script.post("/api/tokens").js()["token"];   // a token minted from the cookie
  script.cookie.clear();
  ASSERT_EQ(script.get("/api/me").status, 200);
  // the user sees every sign-in and token, and which one asks
  auto list = browser.get("/api/tokens").js()["tokens"];
  ASSERT_EQ(list.size(), 3u) << list.dump();
  int current = 0;
  for (const auto& t : list) current += t["current"].get<bool>() ? 1 : 0;
  EXPECT_EQ(current, 1);
  // sign out everywhere from the browser: the laptop's cookie and the script's token end too
  auto out = browser.post("/api/logout?all=1");
  EXPECT_EQ(out.status, 200) << out.body;
  EXPECT_EQ(out.js()["revoked"], 3);
  EXPECT_EQ(browser.get("/api/me").status, 401);
  EXPECT_EQ(laptop.get("/api/me").status, 401);
  EXPECT_EQ(script.get("/api/me").status, 401);
  // a new password (users reset-password) ends every sign-in too
  HttpClient again = signed_in("ana");
  HttpClient token(server->port());
  token.bearer = token.post("/api/tokens", json{{"username", "ana"}, {"password", "ana-password"}}).js()["token"];
  auto& store = server->server().store();
  store.set_password_hash(store.find_user("ana")->id,
                          maglev::server::hash_password("new-password", maglev::server::HashCost::minimal));
  EXPECT_EQ(again.get("/api/me").status, 401);
  EXPECT_EQ(token.get("/api/me").status, 401);
  EXPECT_EQ(HttpClient(server->port()).login("ana", "new-password").status, 200);
}

TEST_F(Hardened, TokensAreListedRevokedOneByOneAndCapped) {
  maglev::server::ServerOptions o;
  o.max_api_tokens_per_user = 3;
  o.max_sign_ins_per_user = 2;
  start(o);
  HttpClient ana = signed_in("ana");
  std::vector<long> ids;
  for (int i = 0; i < 3; ++i) {
    auto r = ana.post("/api/tokens");
    ASSERT_EQ(r.status, 201) << r.body;
    ids.push_back(r.js()["id"]);
  }
  auto over = ana.post("/api/tokens");
  EXPECT_EQ(over.status, 429) << over.body;
  EXPECT_NE(over.body.find("max_api_tokens_per_user"), std::string::npos);
  // revoke one: it no longer signs anything in, and there is room for another
  EXPECT_EQ(ana.del("/api/tokens/" + std::to_string(ids[0])).status, 200);
  EXPECT_EQ(ana.del("/api/tokens/" + std::to_string(ids[0])).status, 404);
  EXPECT_EQ(ana.post("/api/tokens").status, 201);
  // another user's token id is not found
  HttpClient ben = signed_in("ben");
  EXPECT_EQ(ben.del("/api/tokens/" + std::to_string(ids[1])).status, 404);
  // sign-ins past max_sign_ins_per_user end the oldest
  HttpClient second = signed_in("ana");
  HttpClient third = signed_in("ana");
  EXPECT_EQ(ana.get("/api/me").status, 401) << "the oldest sign-in ended";
  EXPECT_EQ(second.get("/api/me").status, 200);
  EXPECT_EQ(third.get("/api/me").status, 200);
}

TEST_F(Hardened, GuessingFromOneAddressNeitherLocksTheUserOutNorAnotherAddress) {
  HttpClient attacker(server->port(), "127.0.0.2");
  // the free failures, then each further try waits (1 s, 2 s, ...): 429 with Retry-After, and the
  // right password does not get through meanwhile
  for (int i = 0; i <= server->options.login_free_failures; ++i) EXPECT_EQ(attacker.login("ana", "guess").status, 401);
  auto r = attacker.login("ana", "ana-password");
  EXPECT_EQ(r.status, 429) << r.body;
  EXPECT_EQ(r.headers["Retry-After"], "1");
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));
  EXPECT_EQ(attacker.login("ana", "guess").status, 401);
  r = attacker.login("ana", "guess");
  EXPECT_EQ(r.status, 429);
  EXPECT_EQ(r.headers["Retry-After"], "2") << "the wait doubles";
  // ana, from her own machine, signs in at once
  HttpClient ana(server->port(), "127.0.0.1");
  EXPECT_EQ(ana.login("ana", "ana-password").status, 200);
  // and the attacker's address may still try other names (within its own, larger allowance)
  EXPECT_EQ(attacker.login("ben", "guess").status, 401);
}

TEST_F(Hardened, AnAddressThatGuessesManyNamesIsSlowedDownAndOthersAreNot) {
  maglev::server::ServerOptions o;
  o.login_free_failures_per_address = 8;
  start(o);
  HttpClient sprayer(server->port(), "127.0.0.3");
  for (int i = 0; i <= 8; ++i) EXPECT_EQ(sprayer.login("user" + std::to_string(i), "guess").status, 401) << i;
  auto r = sprayer.login("fresh-name", "guess");
  EXPECT_EQ(r.status, 429) << r.body;
  EXPECT_FALSE(r.headers["Retry-After"].empty());
  // names that cannot exist count for the address but create no per-name entries
  EXPECT_EQ(sprayer.login(std::string(5000, 'x'), "guess").status, 429);
  EXPECT_EQ(HttpClient(server->port(), "127.0.0.1").login("ben", "ben-password").status, 200);
}

TEST(HardenedThrottle, KeysExpireByTimeAndTheTableStaysBounded) {
  using maglev::server::FailureThrottle;
  FailureThrottle t(1000);
  const FailureThrottle::Policy p{3, 60.0};
  auto now = FailureThrottle::clock::now();
  for (int i = 0; i < 3; ++i) t.failed("k", p, now);
  EXPECT_EQ(t.wait_s("k", now), 0.0);
  t.failed("k", p, now);   // the first past the free ones: wait 1 s
  EXPECT_NEAR(t.wait_s("k", now), 1.0, 1e-9);
  t.failed("k", p, now);
  EXPECT_NEAR(t.wait_s("k", now), 2.0, 1e-9);
  for (int i = 0; i < 20; ++i) t.failed("k", p, now);
  EXPECT_NEAR(t.wait_s("k", now), 60.0, 1e-9) << "capped at max_delay_s";
  // forgotten max_delay_s after the wait ends
  EXPECT_EQ(t.wait_s("k", now + std::chrono::seconds(61)), 0.0);
  t.failed("k", p, now + std::chrono::seconds(200));
  EXPECT_EQ(t.wait_s("k", now + std::chrono::seconds(200)), 0.0) << "counting starts afresh";
  t.succeeded("k");
  // a flood of keys stays within the table's size
  for (int i = 0; i < 200000; ++i) t.failed("flood-" + std::to_string(i), p, now);
  EXPECT_LE(t.size(), 1000u);
}

TEST_F(Hardened, UnknownNamesTakeAsLongAsKnownOnes) {
  maglev::server::ServerOptions o;
  o.password_cost = "interactive";   // RunningServer's minimal cost would make both instant
  o.login_free_failures = 100;
  start(o, false);
  server->server().store().create_user(
      "real", Role::student, maglev::server::hash_password("real-password", maglev::server::HashCost::interactive), 0);
  HttpClient c(server->port());
  auto time_of = [&](const std::string& name) {
    const auto t0 = std::chrono::steady_clock::now();
    EXPECT_EQ(c.login(name, "wrong-password").status, 401);
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  time_of("nobody");   // the dummy hash is made on first use
  std::vector<double> known, unknown;
  for (int i = 0; i < 5; ++i) {
    known.push_back(time_of("real"));
    unknown.push_back(time_of("nobody-" + std::to_string(i)));
  }
  std::sort(known.begin(), known.end());
  std::sort(unknown.begin(), unknown.end());
  std::printf("failed sign-in, median: known name %.3f s, unknown name %.3f s\n", known[2], unknown[2]);
  EXPECT_GT(unknown[2], 0.5 * known[2]);
  EXPECT_LT(unknown[2], 2.0 * known[2]);
}

TEST_F(Hardened, ForwardedHeadersCountOnlyFromTrustedProxies) {
  auto fails_then = [&](HttpClient& c, const std::string& xff_fail, const std::string& xff_then) {
    for (int i = 0; i <= server->options.login_free_failures; ++i)
      c.request(http::verb::post, "/api/login", json{{"username", "ana"}, {"password", "guess"}}.dump(),
                {{"X-Forwarded-For", xff_fail}});
    return c.request(http::verb::post, "/api/login", json{{"username", "ana"}, {"password", "ana-password"}}.dump(),
                     {{"X-Forwarded-For", xff_then}});
  };
  {
    // No trusted proxy: X-Forwarded-For is anyone's to write, and is ignored.
    HttpClient c(server->port(), "127.0.0.2");
    EXPECT_EQ(fails_then(c, "203.0.113.1", "203.0.113.2").status, 429);
    auto r = c.request(http::verb::post, "/api/login", json{{"username", "ben"}, {"password", "ben-password"}}.dump(),
                       {{"X-Forwarded-Proto", "https"}});
    EXPECT_EQ(r.headers["Set-Cookie"].find("Secure"), std::string::npos) << "not from a trusted proxy";
  }
  maglev::server::ServerOptions o;
  o.trusted_proxies = "127.0.0.4, 10.0.0.0/8";
  start(o);
  HttpClient proxy(server->port(), "127.0.0.4");
  // behind the proxy, each client is its own address: one's failures do not hold back another
  EXPECT_EQ(fails_then(proxy, "203.0.113.1", "203.0.113.2").status, 200);
  auto r = proxy.request(http::verb::post, "/api/login", json{{"username", "ana"}, {"password", "ana-password"}}.dump(),
                         {{"X-Forwarded-For", "198.51.100.7, 203.0.113.1"}});
  EXPECT_EQ(r.status, 429) << "the rightmost address that is not a proxy is the client";
  r = proxy.request(http::verb::post, "/api/login", json{{"username", "ana"}, {"password", "ana-password"}}.dump(),
                    {{"X-Forwarded-For", "203.0.113.1, 10.1.2.3"}});
  EXPECT_EQ(r.status, 429) << "a trusted hop is skipped";
  // and the proxy says the request came over TLS: the cookie is Secure
  r = proxy.request(http::verb::post, "/api/login", json{{"username", "ben"}, {"password", "ben-password"}}.dump(),
                    {{"X-Forwarded-For", "198.51.100.9"}, {"X-Forwarded-Proto", "https"}});
  ASSERT_EQ(r.status, 200) << r.body;
  EXPECT_NE(r.headers["Set-Cookie"].find("; Secure"), std::string::npos) << r.headers["Set-Cookie"];
  EXPECT_NE(r.headers["Set-Cookie"].find("HttpOnly"), std::string::npos);
  EXPECT_NE(r.headers["Set-Cookie"].find("SameSite=Strict"), std::string::npos);
}

TEST(ClientAddress, TheRightmostUntrustedHopIsTheClientAndIpv6IsKeyedByItsPrefix) {
  using maglev::server::resolve_client;
  using maglev::server::TrustedProxies;
  const TrustedProxies none;
  EXPECT_EQ(resolve_client(none, "192.0.2.1", "203.0.113.5", "https").address, "192.0.2.1");
  EXPECT_FALSE(resolve_client(none, "192.0.2.1", "", "https").secure);
  const TrustedProxies p("192.0.2.0/24, ::1");
  EXPECT_EQ(resolve_client(p, "192.0.2.1", "203.0.113.5", "").address, "203.0.113.5");
  EXPECT_EQ(resolve_client(p, "192.0.2.1", "203.0.113.5, 192.0.2.9", "").address, "203.0.113.5");
  EXPECT_EQ(resolve_client(p, "192.0.2.1", "garbage, 203.0.113.5", "").address, "203.0.113.5");
  EXPECT_EQ(resolve_client(p, "192.0.2.1", "203.0.113.5:4711", "").address, "203.0.113.5");
  EXPECT_TRUE(resolve_client(p, "192.0.2.1", "", "http, https").secure);
  EXPECT_EQ(resolve_client(p, "::ffff:192.0.2.1", "[2001:db8:1:2:3:4:5:6]:443", "").key, "2001:db8:1:2::/64");
  EXPECT_EQ(resolve_client(p, "::1", "", "").address, "::1");
  EXPECT_THROW(TrustedProxies("10.0.0.0/33"), std::invalid_argument);
  EXPECT_THROW(TrustedProxies("proxy.example"), std::invalid_argument);
}

// ---------------------------------------------------------------- caps

TEST_F(Hardened, ViewersPerSessionAreCapped) {
  maglev::server::ServerOptions o;
  o.max_viewers_per_session = 2;
  start(o);
  HttpClient ana = signed_in("ana");
  auto r = ana.post("/api/sessions", example("cauca_pd_table4.json", 5.0));
  ASSERT_EQ(r.status, 201);
  const std::string id = r.js()["id"];
  Viewer a(server->port(), id, ana.cookie), b(server->port(), id, ana.cookie);
  ASSERT_FALSE(a.handshake_error());
  ASSERT_FALSE(b.handshake_error());
  Viewer c(server->port(), id, ana.cookie);
  EXPECT_TRUE(c.handshake_error());
  EXPECT_EQ(c.handshake_status(), 429);
}

TEST_F(Hardened, JoinCodeGuessesAreSlowedDown) {
  HttpClient ana = signed_in("ana");
  for (int i = 0; i < server->options.join_code_free_failures + 1; ++i)
    EXPECT_EQ(ana.post("/api/courses/join", json{{"join_code", "GUESS" + std::to_string(i)}}).status, 404) << i;
  auto r = ana.post("/api/courses/join", json{{"join_code", "GUESS-MORE"}});
  EXPECT_EQ(r.status, 429) << r.body;
  EXPECT_FALSE(r.headers["Retry-After"].empty());
  EXPECT_EQ(signed_in("ben").post("/api/courses/join", json{{"join_code", "OTHER"}}).status, 404) << "per user";
}

TEST_F(Hardened, QueuedSubmissionsPerUserAreCapped) {
  maglev::server::ServerOptions o;
  o.max_queued_submissions_per_user = 2;
  start(o);
  HttpClient prof = signed_in("prof");
  HttpClient ana = signed_in("ana");
  auto course = prof.post("/api/courses", json{{"name", "control 1"}});
  ASSERT_EQ(course.status, 201);
  const long course_id = course.js()["id"];
  ASSERT_EQ(prof.post("/api/courses/" + std::to_string(course_id) + "/students", json{{"usernames", {"ana"}}}).status, 200);
  // a spec whose grading takes a while (60 s of simulation on four plants)
  json spec = {{"name", "hold"},
               {"preset", "cauca-lowcost"},
               {"reference", {{"type", "constant"}, {"value_m", 0.005}}},
               {"duration_s", 60},
               {"allowed_controller_types", {"pd"}},
               {"rubric", json::array({{{"metric", "iae"}, {"comparison", "at_most"}, {"bound", 1}, {"points", 1}}})},
               {"hidden_plants", json::array({{{"name", "a"}, {"seed", 1}, {"variations", {{"resistance_Ohm", 0.1}}}},
                                              {{"name", "b"}, {"seed", 2}, {"variations", {{"resistance_Ohm", 0.1}}}},
                                              {{"name", "c"}, {"seed", 3}, {"variations", {{"resistance_Ohm", 0.1}}}}})}};
  auto a = prof.post("/api/courses/" + std::to_string(course_id) + "/assignments", json{{"title", "hold"}, {"spec", spec}});
  ASSERT_EQ(a.status, 201) << a.body;
  const std::string target = "/api/assignments/" + std::to_string(a.js()["id"].get<long>()) + "/submissions";
  const json controller = example("cauca_pd_table4.json", 1.0)["controller"];
  std::vector<int> statuses;
  for (int i = 0; i < 4; ++i) statuses.push_back(ana.post(target, json{{"controller", controller}}).status);
  EXPECT_EQ(statuses[0], 202);
  EXPECT_EQ(statuses[3], 429) << "at most two wait for grading";
}

// Found by experiment_fuzz: a document the parser accepts whose simulation diverges within a
// few samples (a coil current of 5 A). Its session used to throw out of the scheduler thread
// and end the server; now it ends as a fault with the reason, and the other sessions run on.
TEST_F(Hardened, ASimulationThatDivergesEndsItsSessionNotTheServer) {
  HttpClient ana = signed_in("ana");
  auto other = ana.post("/api/sessions", json{{"experiment", example("cauca_pd_table4.json", 2.0)}, {"start", true}});
  ASSERT_EQ(other.status, 201);
  json doc = example("cauca_pd_table2.json", 4.0);
  doc["plant"]["initial_state"]["coil_current_A"] = 5;
  auto r = ana.post("/api/sessions", json{{"experiment", doc}, {"start", true}});
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string id = r.js()["id"];
  json st;
  for (int i = 0; i < 100; ++i) {
    st = ana.get("/api/sessions/" + id).js();
    if (st["state"] != "running") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(st["state"], "fault") << st.dump();
  EXPECT_NE(st["reason"].get<std::string>().find("the simulation failed at sample"), std::string::npos) << st.dump();
  EXPECT_NE(st["reason"].get<std::string>().find("diverged"), std::string::npos) << st.dump();
  // the other session completes, and the server serves
  const std::string other_id = other.js()["id"];
  for (int i = 0; i < 200 && ana.get("/api/sessions/" + other_id).js()["state"] == "running"; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_EQ(ana.get("/api/sessions/" + other_id).js()["state"], "completed");
  // the faulted run is stored with the samples before the failure, and replays to the same
  const long run_id = r.js()["run_id"];
  json run;
  for (int i = 0; i < 100; ++i) {
    run = ana.get("/api/runs/" + std::to_string(run_id)).js();
    if (run["outcome"] != "running") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(run["outcome"], "fault");
  auto replay = ana.post("/api/runs/" + std::to_string(run_id) + "/replay");
  EXPECT_EQ(replay.status, 200) << replay.body;
  EXPECT_EQ(replay.js()["matches"], true) << replay.body;
  expect_serving();
}

// OWASP's device cookies: a browser that signed in as a user before is throttled on its own
// failures only, so an address that sprays guesses (a class behind one NAT: here 127.0.0.2)
// slows down every other sign-in from it but not that user's.
TEST_F(Hardened, ABrowserThatSignedInBeforeIsNotHeldBackByGuessesFromItsAddress) {
  maglev::server::ServerOptions o;
  o.login_free_failures_per_address = 6;
  start(o);
  HttpClient ana(server->port(), "127.0.0.2");
  auto first = ana.login("ana", "ana-password");
  ASSERT_EQ(first.status, 200);
  ASSERT_FALSE(ana.device.empty());
  std::string device_set;
  for (const auto& c : first.set_cookies)
    if (c.rfind("maglev_device=", 0) == 0) device_set = c;
  EXPECT_NE(device_set.find("Path=/api/login"), std::string::npos) << device_set;
  EXPECT_NE(device_set.find("HttpOnly"), std::string::npos) << device_set;
  EXPECT_EQ(ana.post("/api/logout").status, 200);
  // the same address sprays guesses until it waits
  HttpClient sprayer(server->port(), "127.0.0.2");
  for (int i = 0; i <= 6; ++i) sprayer.login("user" + std::to_string(i), "guess");
  EXPECT_EQ(sprayer.login("ben", "ben-password").status, 429) << "a browser without a device cookie waits";
  // ana's browser, with its device cookie, signs in
  EXPECT_EQ(ana.login("ana", "ana-password").status, 200);
  // ana's device cookie says nothing for another name, and a forged one nothing at all
  HttpClient borrowed(server->port(), "127.0.0.2");
  borrowed.device = ana.device;
  EXPECT_EQ(borrowed.login("ben", "ben-password").status, 429);
  HttpClient forged(server->port(), "127.0.0.2");
  forged.device = ana.device.substr(0, ana.device.size() - 4) + "AAAA";
  EXPECT_EQ(forged.login("ana", "ana-password").status, 429);
  // failures with the device cookie count for that browser: it waits after its own free ones,
  // while ana's other browsers do not
  HttpClient stolen(server->port(), "127.0.0.3");
  stolen.device = ana.device;
  for (int i = 0; i <= server->options.login_free_failures; ++i) EXPECT_EQ(stolen.login("ana", "guess").status, 401) << i;
  EXPECT_EQ(stolen.login("ana", "ana-password").status, 429);
  EXPECT_EQ(HttpClient(server->port(), "127.0.0.1").login("ana", "ana-password").status, 200);
}
