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
#include <vector>

namespace maglev::server {

struct ServerOptions {
  std::string address = "127.0.0.1";
  int port = 8080;                         // 0: any free port (printed at start)
  std::string database = "data/lab.sqlite";
  std::string web_root = "web/dist";
  std::string migrations = "migrations";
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
  int login_attempts_per_minute = 10;
  double frame_rate_hz = 50.0;
  int ws_queue_frames = 64;                // frames queued per viewer before frames are dropped
  int ws_send_buffer_bytes = 0;            // SO_SNDBUF of a viewer's socket (0: the system's)
  std::string allowed_origins;             // comma-separated; empty: the request's own host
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

}  // namespace maglev::server
