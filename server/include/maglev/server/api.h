// The lab's HTTP API as plain functions from request to response (the Beast examples' style):
// the network code (server.h) calls App::handle for every HTTP request, and tests call it
// without sockets. Routes are listed once in App::routes(); the OpenAPI document
// (server/openapi.json, served at /api/openapi.json) is checked against that list by a test.
#pragma once

#include "maglev/server/auth.h"
#include "maglev/server/options.h"
#include "maglev/server/server_metrics.h"
#include "maglev/server/session_manager.h"
#include "maglev/server/store.h"

#include <boost/beast/http.hpp>

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace maglev::server {

class RigManager;

namespace http = boost::beast::http;
using Request = http::request<http::string_body>;
using Response = http::response<http::string_body>;

struct RequestContext {
  std::string client;   // client address, for login rate limits and logs
};

struct Route {
  http::verb method;
  std::string pattern;  // "/api/runs/{id}"; segments in braces match one path segment
  std::string summary;
};

// The OpenAPI 3 document of the whole API (compiled in from server/openapi.json).
const nlohmann::json& openapi_document();

class GradingJobs;   // grading_jobs.h

class App {
 public:
  App(Store& store, SessionManager& sessions, const ServerOptions& options, ServerMetrics& metrics);
  // The runner of grading jobs (submissions and regrades are queued in the store and the runner
  // woken). Without one, jobs stay queued until a runner starts.
  void set_grading_jobs(GradingJobs* jobs) { grading_jobs_ = jobs; }

  Response handle(const Request& request, const RequestContext& context);

  // A WebSocket upgrade of GET /api/sessions/{id}/stream: checks the token and the Origin
  // header and the caller's right to watch. Returns the session, or sets *refusal.
  std::shared_ptr<LabSession> authorize_stream(const Request& request, Response* refusal);

  // The physical rigs (null on a server without any): rig routes answer 404 "no physical rig".
  void set_rigs(RigManager* rigs) { rigs_ = rigs; }
  static const std::vector<Route>& routes();
  const ServerOptions& options() const { return options_; }
  SessionManager& sessions() { return sessions_; }
  ServerMetrics& metrics() { return metrics_; }

  // Creates the demo instructor and student when the database has no user; returns the lines
  // to print (the passwords, once), or nothing.
  std::vector<std::string> create_demo_accounts();

 private:
  struct Call;
  Response dispatch(Call& call);
  // Courses, assignments, submissions and grades (course_api.cpp); the physical rigs and their
  // queue (rig_api.cpp). Each answers the routes it owns and returns nothing for the others.
  std::optional<Response> dispatch_courses(Call& call);
  std::optional<Response> dispatch_rigs(Call& call);
  std::optional<User> authenticate(const Request& request);

  Store& store_;
  SessionManager& sessions_;
  ServerOptions options_;
  ServerMetrics& metrics_;
  LoginLimiter login_limiter_;
  RigManager* rigs_ = nullptr;
  GradingJobs* grading_jobs_ = nullptr;
};

// Percent-decoding of a URL path or query component; nullopt for a malformed escape.
std::optional<std::string> url_decode(std::string_view text, bool plus_is_space);

}  // namespace maglev::server
