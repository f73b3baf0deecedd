// libFuzzer target: the lab's HTTP request path, bytes in. The bytes are parsed as an HTTP/1.1
// request by Beast's parser with the server's limits (as the network layer does), and the
// request goes through App::respond: routing, authentication, the CSRF checks, body parsing and
// every handler, on an in-memory store with three users (student, instructor, admin) signed in
// by known tokens, a stored run, a course with a join code and an assignment. The seeds
// (fuzz/corpus/http) are requests of every route, with and without those tokens.
//
// Properties: every request gets an answer, never an exception; its status is 1xx..5xx and never
// 500 (an unexpected exception in a handler: a bug); it carries the security headers; a JSON
// answer is valid JSON; an error answer is short. The known tokens are restored after an input
// that revoked them (sign-out), so that the next inputs reach the signed-in routes again.
// Planted bug: a POST under /api/courses refused with 415.
#include "fuzz_common.h"

#include "maglev/server/api.h"
#include "maglev/server/auth.h"
#include "maglev/server/course_store.h"
#include "maglev/server/session_manager.h"
#include "maglev/server/store.h"

#include <boost/asio/buffer.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>

namespace http = boost::beast::http;
using namespace maglev::server;
using maglev_fuzz::check;

namespace {

struct FuzzLab {
  ServerOptions options;
  ServerMetrics metrics;
  std::unique_ptr<Store> store;
  std::unique_ptr<SessionManager> sessions;
  std::unique_ptr<App> app;
  struct Known {
    std::string token, kind;
    std::int64_t user = 0;
  };
  std::vector<Known> tokens;

  FuzzLab() {
    const char* migrations = std::getenv("MAGLEV_MIGRATIONS");
    options.migrations = migrations ? migrations : "migrations";
    options.password_cost = "minimal";
    options.demo_accounts = false;
    options.max_session_s = 2.0;
    options.max_samples_per_run = 20000;
    options.max_sessions_total = 16;
    options.idle_timeout_s = 2.0;
    options.max_user_storage_bytes = 64 << 20;
    const auto web = std::filesystem::temp_directory_path() / ("maglev-http-fuzz-" + std::to_string(::getpid()));
    std::filesystem::create_directories(web / "assets");
    std::ofstream(web / "index.html") << "<!doctype html><title>lab</title>";
    std::ofstream(web / "assets" / "app.js") << "console.log(1)";
    options.web_root = web.string();
    store = open_sqlite_store(":memory:", options.migrations);
    sessions = std::make_unique<SessionManager>(*store, options, metrics);
    app = std::make_unique<App>(*store, *sessions, options, metrics);
    const auto hash = hash_password("fuzz-password", HashCost::minimal);
    const auto ana = store->create_user("ana", Role::student, hash, 0);
    const auto prof = store->create_user("prof", Role::instructor, hash, 0);
    const auto root = store->create_user("root", Role::admin, hash, 0);
    tokens = {{"student-token", "api", ana}, {"student-cookie", "session", ana}, {"teacher-token", "api", prof},
              {"admin-token", "api", root}};
    restore();
    // a stored run of ana's (run 1)
    RunStart rs;
    rs.owner_id = ana;
    rs.document = {{"plant", {{"preset", "cauca-lowcost"}}},
                   {"controller", {{"type", "pd"}, {"from_paper", "table-4"}}},
                   {"reference", {{"type", "constant"}, {"value_m", 0.005}}},
                   {"sample_time_s", 0.001},
                   {"duration_s", 0.01}};
    rs.preset = "cauca-lowcost";
    rs.controller_type = "pd";
    rs.rig = "sim:cauca-lowcost";
    rs.sample_time_s = 0.001;
    rs.samples_planned = 10;
    rs.columns = {"t_s", "reference_m", "gap_m"};
    rs.software_version = "fuzz";
    const auto run = store->create_run(rs);
    store->append_trace_chunk(run, {0, 10, std::vector<unsigned char>(10 * 3 * 8, 0)});
    store->finish_run(run, {"completed", "", nullptr, 10, 0, 1});
    // a course (join code FUZZJOIN) with ana in it, and an assignment
    auto& courses = store->courses();
    const auto course = courses.create_course("control", prof, [] { return std::string("FUZZJOIN"); }, 0);
    courses.enrol(course, ana, 0);
    AssignmentRecord a;
    a.course_id = course;
    a.title = "hold";
    a.spec = {{"name", "hold"},
              {"preset", "cauca-lowcost"},
              {"reference", {{"type", "constant"}, {"value_m", 0.005}}},
              {"duration_s", 0.2},
              {"allowed_controller_types", {"pd"}},
              {"rubric", nlohmann::json::array({{{"metric", "iae"}, {"comparison", "at_most"}, {"bound", 1}, {"points", 1}}})}};
    a.max_points = 1;
    courses.create_assignment(a);
  }
  // The known tokens, made again when an input revoked them.
  void restore() {
    for (const auto& t : tokens)
      if (!store->find_token(token_hash(t.token), 0))
        store->create_token(token_hash(t.token), {t.user, t.kind, std::int64_t{1} << 50, 0, 0});
  }
};

FuzzLab& lab() {
  static FuzzLab* l = new FuzzLab();   // never destroyed: libFuzzer exits without running destructors
  return *l;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzLab& L = lab();
  http::request_parser<http::string_body> parser;
  parser.eager(true);
  parser.header_limit(static_cast<std::uint32_t>(L.options.max_header_bytes));
  parser.body_limit(static_cast<std::uint64_t>(L.options.max_body_bytes));
  boost::beast::error_code ec;
  std::size_t used = 0;
  while (used < size && !parser.is_done()) {
    const std::size_t n = parser.put(boost::asio::buffer(data + used, size - used), ec);
    if (ec == http::error::need_more) {
      ec = {};
      if (n == 0) break;
    }
    if (ec) return 0;   // the network layer answers these itself (400, 413, 414, 431)
    if (n == 0) break;
    used += n;
  }
  if (!parser.is_done()) {
    if (!parser.got_some()) return 0;
    parser.put_eof(ec);
    if (ec || !parser.is_done()) return 0;
  }
  Request req = parser.release();
  if (boost::beast::websocket::is_upgrade(req)) {
    Response refusal;
    if (!L.app->authorize_stream(req, RequestContext{"127.0.0.1"}, &refusal)) {
      check(refusal.result_int() >= 400 && refusal.result_int() < 600, "a stream refusal that is not an error");
      check(nlohmann::json::accept(refusal.body()), "a stream refusal that is not JSON");
    }
    return 0;
  }
  const Response res = L.app->handle(req, RequestContext{"127.0.0.1"});
  const unsigned status = res.result_int();
  check(status >= 100 && status < 600, "status " + std::to_string(status));
  check(status != 500, "500 for " + std::string(req.method_string()) + " " + std::string(req.target()) + ": " + res.body());
  check(res.find("Content-Security-Policy") != res.end(), "an answer without its Content-Security-Policy");
  const std::string_view type = res[http::field::content_type];
  if (type == "application/json") check(nlohmann::json::accept(res.body()), "a JSON answer that is not JSON");
  if (status >= 400) check(res.body().size() < 40000, "an error answer of " + std::to_string(res.body().size()) + " bytes");
  if (maglev_fuzz::planted() && status == 415 && req.target().starts_with("/api/courses")) maglev_fuzz::planted_bug();
  L.restore();
  return 0;
}
