// Options of `maglev-lab serve`: from built-in defaults, then a JSON config file
// (--config FILE or MAGLEV_CONFIG), then environment variables (MAGLEV_<NAME>), then the command
// line (--name value); later sources win. Every option, its default and its range is listed
// once in option_table(), which also writes --help and docs/server.md's reference.
#pragma once

#include "maglev/server/auth.h"

#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace maglev::server {

struct ServerOptions {
  std::string address = "127.0.0.1";
  int port = 8080;                         // 0: any free port (printed at start)
  std::string database = "data/lab.sqlite";
  std::string web_root = "web/dist";
  std::string migrations = "migrations";
  // Several servers on one PostgreSQL database (docs/scale-out.md):
  std::string server_id;                   // this server's name in the cluster; empty: host name and a random suffix
  std::string internal_url;                // where the other servers reach this one; empty: http://address:port
  double lease_s = 10.0;                   // its lease: dead to the others this long after its last renewal
  int threads = 2;                         // network (HTTP/WebSocket) threads
  int handler_threads = 2;                 // threads answering HTTP requests (hashing, SQLite, replays)
  int scheduler_threads = 1;               // real-time session loops
  int writer_nice = 0;                     // nice value of the storage writer thread
  std::int64_t max_body_bytes = 1 << 20;   // 1 MiB
  std::int64_t max_ws_message_bytes = 64 * 1024;
  int max_sessions_per_user = 4;
  int max_sessions_total = 1000;
  double max_session_s = 600.0;            // longest real-time session (experiment duration)
  double idle_timeout_s = 300.0;           // a created or paused session with no action is stopped
  // Sign-in throttling (docs/security.md): failures past the free ones make each further try
  // wait, twice as long each time up to login_max_delay_s (429 with Retry-After meanwhile).
  int login_free_failures = 5;             // per (user name, client address)
  int login_free_failures_per_address = 100;   // per client address (a class behind one NAT)
  double login_max_delay_s = 900.0;
  int join_code_free_failures = 10;        // wrong join codes per user before they wait
  // The real client address and scheme: X-Forwarded-For and X-Forwarded-Proto are believed
  // only from these peers (comma-separated addresses or CIDR blocks, e.g. "127.0.0.1,10.0.0.0/8").
  std::string trusted_proxies;
  std::string frame_ancestors = "'none'";  // the CSP frame-ancestors of every page
  int max_connections = 2000;              // TCP connections at once (HTTP and WebSocket)
  std::int64_t max_header_bytes = 16 * 1024;   // request line and headers (431 beyond)
  std::int64_t max_target_bytes = 8 * 1024;    // request line (414 beyond)
  // Caps per user and per session (429 beyond).
  int max_api_tokens_per_user = 20;        // live Bearer tokens
  int max_sign_ins_per_user = 20;          // live session cookies; a new sign-in ends the oldest
  int max_viewers_per_session = 8;
  int max_queued_submissions_per_user = 3; // submissions waiting for (or in) grading
  // Resources (docs/security.md): samples per run and stored bytes per user (413 beyond), live
  // trace memory of all sessions (429 beyond), the storage writer's backlog (503 beyond).
  std::int64_t max_samples_per_run = 1000000;
  std::int64_t max_live_trace_bytes = std::int64_t{4} << 30;
  std::int64_t max_user_storage_bytes = std::int64_t{1} << 30;   // 0: no quota
  std::int64_t store_queue_high_water_bytes = std::int64_t{256} << 20;
  int max_concurrent_replays = 1;          // replays run at once (the others wait: 429)
  int max_concurrent_designs = 1;          // long design views (POST /api/design) computed at once (429 beyond)
  double frame_rate_hz = 50.0;
  int ws_queue_frames = 64;                // frames queued per viewer before frames are dropped
  int ws_send_buffer_bytes = 0;            // SO_SNDBUF of a viewer's socket (0: the system's)
  std::string allowed_origins;             // comma-separated; empty: the request's own host
  std::string public_url;                  // https://lab.example.edu (LTI); empty: the request's Host
  double lti_key_lead_s = 3600.0;          // a new LTI tool key is published this long before it signs
  std::string lti_insecure_platform_hosts; // hosts whose LTI platform URLs may be http (tests)
  std::string lti_private_hosts;           // hosts the LTI tool may reach at non-public addresses
  std::string password_cost = "interactive";   // interactive | moderate | minimal (tests only)
  bool demo_accounts = true;               // create a demo instructor and student on an empty database
  double token_lifetime_s = 7 * 24 * 3600.0;
  std::string rigs;                        // rig config file (docs/rig.md); empty: no physical rig
  double rig_viewer_timeout_s = 5.0;       // physical rig session without a viewer this long: stopped
  double rig_idle_s = 120.0;               // slot released when its holder runs nothing this long
  double rig_sample_timeout_periods = 10.0; // missing samples before a rig session faults
  int rig_realtime_priority = 10;          // SCHED_FIFO priority of the rig threads (0: normal scheduling)

  HashCost hash_cost() const;
};

class OptionsError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct OptionInfo {
  std::string name;          // command-line name (--name), config-file key (name with _), env MAGLEV_NAME
  std::string description;
  std::string default_text;
};
std::vector<OptionInfo> option_table();

// Builds the options from args (without the program and "serve" words), the environment (a
// copy of environ as name → value) and the config file they name. Throws OptionsError naming
// the option, the value and what is accepted. Sets *help when --help was given.
ServerOptions parse_server_options(const std::vector<std::string>& args,
                                   const std::map<std::string, std::string>& environment, bool* help);
std::string options_help();

// The options of a config file's text (a JSON object of option names to values) applied to o;
// `name` names the file in messages. Throws OptionsError. check_server_options checks what
// parse_server_options checks after all sources (throws OptionsError).
void apply_config_text(ServerOptions& o, std::string_view text, const std::string& name);
void check_server_options(const ServerOptions& o);

}  // namespace maglev::server
