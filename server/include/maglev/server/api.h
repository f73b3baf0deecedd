// The lab's HTTP API as plain functions from request to response (the Beast examples' style):
// the network code (server.h) calls App::respond for every HTTP request, and tests call it
// without sockets. Each route is {method, pattern, summary, handler}, listed once in one table
// (App::routes(), gathered from one file per resource in server/lib/routes/); the OpenAPI
// document (server/openapi.json, served at /api/openapi.json) is checked against it by a test.
#pragma once

#include "maglev/server/auth.h"
#include "maglev/server/client_address.h"
#include "maglev/server/cluster.h"
#include "maglev/server/options.h"
#include "maglev/server/server_metrics.h"
#include "maglev/server/session_manager.h"
#include "maglev/server/station_link.h"
#include "maglev/server/store.h"

#include <boost/beast/http.hpp>

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace maglev::server {

class RigManager;

namespace http = boost::beast::http;
using Request = http::request<http::string_body>;
using Response = http::response<http::string_body>;

struct RequestContext {
  std::string peer;     // the connection's remote address (the client, or a reverse proxy)
};

// A long answer produced piece by piece (a trace export): the network layer writes the head
// with chunked transfer encoding, then asks for each next piece on a handler thread once the
// previous one is written, so that memory stays flat whatever the length, and a long export
// holds a handler thread only a piece at a time.
class BodySource {
 public:
  virtual ~BodySource() = default;
  // Appends the next piece (about 256 KiB at most) to `out`; false when there is none left.
  // Throws (a storage error): the answer is then cut off, which the client sees as an error.
  virtual bool next(std::string& out) = 0;
};

struct Answer {
  Answer() = default;
  Answer(Response r) : response(std::move(r)) {}   // NOLINT: every plain answer is one
  Response response;                    // the whole answer, or the head of a streamed one
  std::unique_ptr<BodySource> stream;   // set: the body comes from here
};

struct Lab;    // the services the handlers use (server/lib/routes/lab.h)
struct Call;   // one request being answered: its user, path parameters, query (server/lib/api_util.h)

// A route's handler: a plain function from the request to its answer. It throws an HttpError
// or a domain error to refuse; App::respond turns every error into an answer.
using Handler = Answer (*)(Lab& lab, Call& call);

struct Route {
  http::verb method;
  std::string pattern;  // "/api/runs/{id}"; segments in braces match one path segment
  std::string summary;
  Handler handler = nullptr;
  // Exempt from the CSRF checks of state-changing requests (JSON only, same origin): for a
  // route that a foreign site posts to by design (the LTI login and launch of an LMS).
  bool cross_site = false;
  // A same-origin HTML form post (one of the lab's own pages navigates with it): exempt from the
  // JSON-only check, not from the same-origin one.
  bool form_post = false;
};

// The OpenAPI 3 document of the whole API (compiled in from server/openapi.json).
const nlohmann::json& openapi_document();

class GradingJobs;   // grading_jobs.h
class LtiTool;       // lti.h
class ScoreOutbox;   // score_outbox.h

class App {
 public:
  ~App();
  App(Store& store, SessionManager& sessions, const ServerOptions& options, ServerMetrics& metrics);
  // The runner of grading jobs (submissions and regrades are queued in the store and the runner
  // woken). Without one, jobs stay queued until a runner starts.
  void set_grading_jobs(GradingJobs* jobs);
  // The outbox of scores for the LMSs (score_outbox.h); without one, no score is sent.
  void set_score_outbox(ScoreOutbox* outbox);

  // Answers a request. Never throws: an error of any kind becomes a JSON error answer (an
  // unexpected one a logged 500), and every answer carries the security headers.
  Answer respond(const Request& request, const RequestContext& context);
  // respond() with a streamed body collected into the answer (tests, fuzzing).
  Response handle(const Request& request, const RequestContext& context);

  // A WebSocket upgrade of GET /api/sessions/{id}/stream: checks the token and the Origin
  // header, the caller's right to watch and the session's viewer cap. Returns the session, or
  // sets *refusal.
  std::shared_ptr<LabSession> authorize_stream(const Request& request, const RequestContext& context,
                                               Response* refusal);

  // A WebSocket upgrade of GET /api/stations/link (docs/rig-station.md): a rig station with its
  // token (Authorization: Bearer mls_...). Returns the station's id, or 0 and sets *refusal.
  std::int64_t authorize_station(const Request& request, Response* refusal);
  bool is_station_link(const Request& request) const;
  // The stations connected now (shown by GET /api/admin/stations), and the store's record of
  // a station's last link.
  StationRegistry& station_links();
  void station_seen(std::int64_t station_id, const std::string& hello_text);
  bool station_live(std::int64_t station_id);   // registered and not revoked
  // The station's link for this server (cluster_store.h): nullopt when taken, else the server
  // that holds it. Without a cluster (tests), always taken. Throws StoreError when the store
  // fails: the link is refused for now (retry) and the station tries again.
  // *claim: this claim's number, for its release.
  std::optional<std::string> claim_station_link(std::int64_t station_id, std::uint64_t* claim);
  // Releases the link, unless a newer claim of the station (a reconnection) replaced this one.
  void release_station_link(std::int64_t station_id, std::uint64_t claim);

  // The headers every answer carries (Content-Security-Policy, Referrer-Policy, ...); also for
  // the answers the network layer makes itself (413, 414, 431).
  void add_security_headers(Response& response) const;
  // Who sent the request (behind trusted proxies: client_address.h).
  ClientInfo client_of(const Request& request, const RequestContext& context) const;

  // The servers of the database (cluster.h): a request for a session that another live server
  // holds is proxied there (server.cpp). Without one (tests), every session is here.
  void set_cluster(ClusterMember* cluster);
  ClusterMember* cluster();
  // Where to proxy a request for /api/sessions/{id} or below it: the internal address of the
  // server that holds the session, when that is another server with a running lease and the
  // request comes from a client, not from a server (X-Maglev-Hop). nullopt: answered here.
  std::optional<InternalAddress> proxy_target(const Request& request);
  // A stream upgrade for a session that has ended (here or on a server since gone): the text
  // of its final "stopped" event, when the caller may watch the session; nullopt otherwise.
  std::optional<std::string> ended_stream(const Request& request, const RequestContext& context);
  // Whether the request's path is /api/sessions/{id}/stream with a session id.
  bool is_session_stream(const Request& request) const;

  // The physical rigs (null on a server without any): rig routes answer 404 "no physical rig".
  void set_rigs(RigManager* rigs);
  RigManager* rigs();
  // The registered station's name ("" when there is none of that id).
  std::string station_name(std::int64_t station_id);
  static const std::vector<Route>& routes();
  const ServerOptions& options() const { return options_; }
  SessionManager& sessions();
  ServerMetrics& metrics();
  LtiTool& lti();

  // Creates the demo instructor and student when the database has no user; returns the lines
  // to print (the passwords, once), or nothing.
  std::vector<std::string> create_demo_accounts();

 private:
  // Finds the route (the router: the only place that compares paths with patterns), signs the
  // caller in, checks CSRF, and calls the handler; a path outside the API is a static file.
  Answer dispatch(Call& call);
  // The signed-in user of a token (Bearer header first, then the session cookie).
  void authenticate(Call& call);
  // The CSRF defence of a state-changing request that is not Bearer-authenticated
  // (docs/security.md): application/json (415) and a same-origin Origin or Sec-Fetch-Site (403).
  void check_cross_site(const Call& call) const;
  // Whether an Origin header value is this server's own (or an allowed one).
  bool origin_allowed(const Request& request, const ClientInfo& client, std::string_view origin) const;

  ServerOptions options_;
  TrustedProxies proxies_;
  // The Content-Security-Policy header's value, made again when LTI platforms are registered or
  // removed (their origins may frame the lab); read by every answer.
  struct SecurityPolicy {
    std::string header;
    bool deny_frames = true;   // X-Frame-Options: DENY too
  };
  void update_security_policy();
  std::shared_ptr<const SecurityPolicy> security_policy_;
  std::unique_ptr<LtiTool> lti_;       // the LTI 1.3 tool (its keys, logins, launches)
  std::unique_ptr<Lab> lab_;           // what the handlers use
  // The newest claim of each station's link on this server (claim_station_link): only that
  // claim's end releases it, not that of a link it replaced.
  std::mutex station_claims_mutex_;
  std::map<std::int64_t, std::uint64_t> station_claims_;
  std::uint64_t next_station_claim_ = 0;
};

// Percent-decoding of a URL path or query component; nullopt for a malformed escape.
std::optional<std::string> url_decode(std::string_view text, bool plus_is_space);

}  // namespace maglev::server
