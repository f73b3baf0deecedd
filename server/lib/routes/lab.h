// What the route handlers work with, and the route table of each resource. Internal to the
// server library: App (api.cpp) owns one Lab and gathers the tables in App::routes().
//
// A handler is a plain function `Answer f(Lab&, Call&)` in the file of its resource; it reads
// the request from the Call (path parameters already matched by the router, the user already
// signed in) and answers or throws. Nothing outside the router compares paths with patterns.
#pragma once

#include "api_util.h"

#include "maglev/server/auth.h"
#include "maglev/server/station_link.h"

#include <atomic>
#include <functional>
#include <string>
#include <vector>

namespace maglev::server {

class GradingJobs;
class LtiTool;
class ScoreOutbox;
class RigManager;

class ClusterMember;  // cluster.h

struct Lab {
  Lab(Store& store_, SessionManager& sessions_, const ServerOptions& options_, ServerMetrics& metrics_)
      : store(store_), sessions(sessions_), options(options_), metrics(metrics_) {}
  Lab(const Lab&) = delete;
  Lab& operator=(const Lab&) = delete;

  Store& store;
  SessionManager& sessions;
  const ServerOptions& options;
  ServerMetrics& metrics;
  RigManager* rigs = nullptr;              // null: the server has no physical rig
  GradingJobs* grading_jobs = nullptr;     // null: jobs stay queued until a runner starts
  LtiTool* lti = nullptr;                  // the LTI 1.3 tool (lti_routes.cpp)
  ScoreOutbox* scores = nullptr;           // scores for the LMSs (null: none are sent)
  ClusterMember* cluster = nullptr;        // the servers of the database (null: every session is here)
  StationRegistry station_links;           // the rig stations connected now (docs/rig-station.md)
  std::function<void()> platforms_changed; // an LTI platform was registered or removed (the CSP's frame-ancestors)
  FailureThrottle sign_in_throttle;        // failed sign-ins (auth_routes.cpp)
  FailureThrottle join_throttle{20000};    // wrong join codes (course_routes.cpp)
  std::string device_key;                  // signs the device cookies (Store::server_secret)
  std::atomic<int> replays_running{0};     // replays computing now (run_routes.cpp)
  std::atomic<int> designs_running{0};     // design views computing now (preset_routes.cpp)
};

// Counts a computation (a replay, design views) running for as long as it lives; past `limit`
// at once it refuses with 429 and Retry-After, naming the option that sets the limit.
class ComputeSlot {
 public:
  ComputeSlot(std::atomic<int>& running, int limit, const std::string& what, const std::string& option);
  ~ComputeSlot() { running_.fetch_sub(1); }
  ComputeSlot(const ComputeSlot&) = delete;
  ComputeSlot& operator=(const ComputeSlot&) = delete;

 private:
  std::atomic<int>& running_;
};

// The routes of each resource, in the order the router tries them.
std::vector<Route> ops_routes();          // ops_routes.cpp: health, metrics, OpenAPI, version
std::vector<Route> auth_routes();         // auth_routes.cpp: sign-in, sign-out, me, tokens
std::vector<Route> user_routes();         // user_routes.cpp: accounts (admin)
std::vector<Route> preset_routes();       // preset_routes.cpp: presets and the design preview
std::vector<Route> session_routes();      // session_routes.cpp: live sessions
std::vector<Route> run_routes();          // run_routes.cpp: stored runs, exports, replay
std::vector<Route> rig_routes();          // rig_routes.cpp: physical rigs and their queues
std::vector<Route> course_routes();       // course_routes.cpp: courses and enrolments
std::vector<Route> assignment_routes();   // assignment_routes.cpp: assignments, submissions, grades
std::vector<Route> job_routes();          // job_routes.cpp: grading jobs
std::vector<Route> lti_routes();          // lti_routes.cpp: LTI 1.3 keys, login, launch; platforms (admin)
std::vector<Route> station_routes();      // station_routes.cpp: the registered rig stations (admin)

// A new browser sign-in of `user` (auth_routes.cpp): its session token, the oldest past
// max_sign_ins_per_user ended; returns the Set-Cookie value of its session cookie.
// framed: for a page inside another site's iframe (an LMS): SameSite=None, Secure, Partitioned.
std::string browser_session_cookie(Lab& lab, const User& user, bool secure, bool framed, std::int64_t now_ms);

// A path outside the API: a file of the front end (static_files.cpp).
Answer static_file(const Lab& lab, const Call& call, const std::string& path, const std::vector<std::string>& segments);

}  // namespace maglev::server
