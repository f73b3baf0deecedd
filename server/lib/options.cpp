// `maglev-lab serve` options: defaults < config file < environment < command line.
#include "maglev/server/options.h"

#include "maglev/server/cluster.h"

#include "maglev/config/json_text.h"
#include "maglev/server/client_address.h"

#include <nlohmann/json.hpp>

#include <cctype>
#include <cmath>
#include <fstream>
#include <functional>
#include <sstream>

namespace maglev::server {
namespace {

struct Field {
  OptionInfo info;
  std::function<void(ServerOptions&, const std::string&)> set;
  std::function<std::string(const ServerOptions&)> get;
};

long long to_integer(const std::string& name, const std::string& v, long long lo, long long hi) {
  size_t used = 0;
  long long x = 0;
  try {
    x = std::stoll(v, &used);
  } catch (...) {
    used = 0;
  }
  if (used != v.size() || v.empty() || x < lo || x > hi) {
    std::ostringstream os;
    os << "option " << name << " = '" << config::excerpt(v) << "': must be an integer in [" << lo << ", " << hi << "]";
    throw OptionsError(os.str());
  }
  return x;
}

double to_real(const std::string& name, const std::string& v, double lo, double hi) {
  size_t used = 0;
  double x = 0;
  try {
    x = std::stod(v, &used);
  } catch (...) {
    used = 0;
  }
  if (used != v.size() || v.empty() || !std::isfinite(x) || x < lo || x > hi) {
    std::ostringstream os;
    os << "option " << name << " = '" << config::excerpt(v) << "': must be a number in [" << lo << ", " << hi << "]";
    throw OptionsError(os.str());
  }
  return x;
}

bool to_bool(const std::string& name, const std::string& v) {
  if (v == "true" || v == "1" || v == "yes") return true;
  if (v == "false" || v == "0" || v == "no") return false;
  throw OptionsError("option " + name + " = '" + config::excerpt(v) + "': must be true or false");
}

#define STR_FIELD(member, desc)                                                              \
  Field{{#member, desc, ServerOptions{}.member},                                             \
        [](ServerOptions& o, const std::string& v) { o.member = v; },                        \
        [](const ServerOptions& o) { return o.member; }}
#define INT_FIELD(member, lo, hi, desc)                                                     \
  Field{{#member, desc, std::to_string(ServerOptions{}.member)},                            \
        [](ServerOptions& o, const std::string& v) {                                        \
          o.member = static_cast<decltype(o.member)>(to_integer(#member, v, lo, hi));       \
        },                                                                                  \
        [](const ServerOptions& o) { return std::to_string(o.member); }}
#define REAL_FIELD(member, lo, hi, desc)                                                    \
  Field{{#member, desc, fmt(ServerOptions{}.member)},                                       \
        [](ServerOptions& o, const std::string& v) { o.member = to_real(#member, v, lo, hi); }, \
        [](const ServerOptions& o) { return fmt(o.member); }}

std::string fmt(double x) {
  std::ostringstream os;
  os << x;
  return os.str();
}

const std::vector<Field>& fields() {
  static const std::vector<Field> table = {
      STR_FIELD(address, "address to listen on"),
      INT_FIELD(port, 0, 65535, "TCP port (0: any free port, printed at start)"),
      STR_FIELD(database, "SQLite database file (created with its folder when absent), or a PostgreSQL database postgresql://user[:password]@host[:port]/db (docs/scale-out.md)"),
      STR_FIELD(web_root, "folder of the built front end served at / (web/dist)"),
      STR_FIELD(migrations, "folder of the numbered SQL migrations applied at start"),
      STR_FIELD(server_id, "this server's name among the servers of one database (empty: the host name and a random suffix, new at every start)"),
      STR_FIELD(internal_url, "where the other lab servers of the database reach this one, http://host:port (empty: http://address:port); they proxy its sessions' requests and streams there"),
      REAL_FIELD(lease_s, 0.2, 3600.0, "this server's lease, s: renewed every third of it; a server that stops renewing is dead to the others after it (its live runs end aborted)"),
      INT_FIELD(threads, 1, 64, "network threads (HTTP and WebSocket)"),
      INT_FIELD(handler_threads, 1, 64, "threads answering HTTP requests (password hashing, SQLite writes, replays), off the network threads"),
      INT_FIELD(scheduler_threads, 1, 64, "threads running the real-time session loops"),
      INT_FIELD(writer_nice, 0, 19, "nice value of the storage writer thread (0-19); above 0 the loops gain on a machine only the server loads, but other load can then hold the writer back more than a second (docs/server.md)"),
      INT_FIELD(max_body_bytes, 1024, 1LL << 30, "largest request body accepted (413 beyond)"),
      INT_FIELD(max_ws_message_bytes, 256, 1LL << 24, "largest WebSocket message accepted from a client"),
      INT_FIELD(max_sessions_per_user, 1, 10000, "live sessions one user may hold at once"),
      INT_FIELD(max_sessions_total, 1, 100000, "live sessions on this server at once"),
      REAL_FIELD(max_session_s, 0.001, 86400.0, "longest experiment duration of a real-time session, s"),
      REAL_FIELD(idle_timeout_s, 1.0, 86400.0, "a created or paused session untouched this long is stopped, s"),
      INT_FIELD(login_free_failures, 1, 1000, "failed sign-ins per user name and client address before each further try waits (1 s, doubling; 429 with Retry-After)"),
      INT_FIELD(login_free_failures_per_address, 1, 1000000, "failed sign-ins per client address (any user name) before each further try waits"),
      REAL_FIELD(login_max_delay_s, 1.0, 86400.0, "longest wait between sign-in tries after failures, s (failures are forgotten this long after the last)"),
      INT_FIELD(join_code_free_failures, 1, 1000, "wrong join codes per user before each further try waits (429)"),
      STR_FIELD(trusted_proxies, "comma-separated addresses or CIDR blocks of reverse proxies whose X-Forwarded-For and X-Forwarded-Proto are believed (empty: none)"),
      STR_FIELD(frame_ancestors, "CSP frame-ancestors of every page: who may show the lab in a frame ('none': nobody)"),
      INT_FIELD(max_connections, 16, 1000000, "TCP connections (HTTP and WebSocket) open at once; one more is closed at once"),
      INT_FIELD(max_header_bytes, 1024, 1 << 20, "largest request line and headers accepted, bytes (431 beyond)"),
      INT_FIELD(max_target_bytes, 256, 1 << 20, "longest request target (path and query) accepted, bytes (414 beyond)"),
      INT_FIELD(max_api_tokens_per_user, 1, 100000, "live API (Bearer) tokens one user may hold (429 beyond)"),
      INT_FIELD(max_sign_ins_per_user, 1, 100000, "live browser sign-ins (session cookies) of one user; a new one ends the oldest"),
      INT_FIELD(max_viewers_per_session, 1, 10000, "WebSocket viewers of one session at once (429 beyond)"),
      INT_FIELD(max_queued_submissions_per_user, 1, 10000, "submissions of one user waiting for or in grading (429 beyond)"),
      INT_FIELD(max_samples_per_run, 1000, 1LL << 40, "most samples one run may have: duration_s / sample_time_s (413 beyond)"),
      INT_FIELD(max_live_trace_bytes, 1 << 20, 1LL << 50, "trace memory of all live sessions together, bytes; a session that would pass it is refused (429)"),
      INT_FIELD(max_user_storage_bytes, 0, 1LL << 50, "stored bytes (documents and traces) of one user's runs, live ones at their planned size (413 beyond; 0: no quota)"),
      INT_FIELD(store_queue_high_water_bytes, 1 << 20, 1LL << 40, "storage writer backlog, bytes, above which new sessions are refused (503); live sessions' writes are never refused"),
      INT_FIELD(max_concurrent_replays, 1, 64, "replays (POST /api/runs/{id}/replay) computed at once; another waits its turn as 429"),
      INT_FIELD(max_concurrent_designs, 1, 64, "long design views (POST /api/design: over 2e5 predicted samples, 101 locus values or 1000 frequencies) computed at once; another waits its turn as 429"),
      REAL_FIELD(frame_rate_hz, 1.0, 1000.0, "WebSocket frames per second sent to each viewer"),
      INT_FIELD(ws_queue_frames, 1, 100000, "frames queued for a slow viewer before frames are dropped"),
      INT_FIELD(ws_send_buffer_bytes, 0, 1 << 26, "kernel send buffer of a viewer's socket, bytes (0: the system's)"),
      STR_FIELD(allowed_origins, "comma-separated Origins allowed to open WebSockets (empty: the Host itself)"),
      STR_FIELD(public_url, "the lab's address as browsers and LMSs reach it (https://lab.example.edu): LTI redirect and launch URLs; empty: from each request's Host"),
      REAL_FIELD(lti_key_lead_s, 0.0, 30 * 86400.0, "LTI: a new tool key is published this long before it signs, s (platforms cache keys)"),
      STR_FIELD(lti_insecure_platform_hosts, "LTI: comma-separated hosts whose platform URLs may be plain http (test LMSs on loopback); empty: https only"),
      STR_FIELD(lti_private_hosts, "LTI: comma-separated hosts the lab may reach at loopback, private or link-local addresses (an LMS in the campus network); others are refused"),
      STR_FIELD(password_cost, "argon2id cost: interactive, moderate, or minimal (tests only)"),
      Field{{"demo_accounts", "create a demo instructor and student on an empty database", "true"},
            [](ServerOptions& o, const std::string& v) { o.demo_accounts = to_bool("demo_accounts", v); },
            [](const ServerOptions& o) { return std::string(o.demo_accounts ? "true" : "false"); }},
      REAL_FIELD(token_lifetime_s, 60.0, 365 * 86400.0, "lifetime of a login or API token, s"),
      STR_FIELD(rigs, "JSON file declaring the physical rigs (docs/rig.md); empty: no physical rig"),
      REAL_FIELD(rig_viewer_timeout_s, 0.5, 3600.0, "a session on a physical rig with no viewer this long is stopped and the rig made safe, s"),
      REAL_FIELD(rig_idle_s, 1.0, 86400.0, "a rig slot whose holder runs no session this long is released, s"),
      REAL_FIELD(rig_sample_timeout_periods, 2.0, 1000.0, "sample periods without a sample from the rig before its session faults"),
      INT_FIELD(rig_realtime_priority, 0, 99, "SCHED_FIFO priority of the rig threads (0: normal scheduling; needs CAP_SYS_NICE)"),
  };
  return table;
}

const Field* find(const std::string& name) {
  for (const auto& f : fields())
    if (f.info.name == name) return &f;
  return nullptr;
}

std::string upper(std::string s) {
  for (char& c : s) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return s;
}

void check(const ServerOptions& o) {
  if (o.password_cost != "interactive" && o.password_cost != "moderate" && o.password_cost != "minimal")
    throw OptionsError("option password_cost = '" + config::excerpt(o.password_cost) +
                       "': must be interactive, moderate or minimal");
  try {
    TrustedProxies check_proxies(o.trusted_proxies);
  } catch (const std::invalid_argument& e) {
    throw OptionsError(std::string("option trusted_proxies: ") + e.what());
  }
  // It goes into a header: sources separated by spaces, nothing that could end the header or
  // the directive.
  if (o.frame_ancestors.empty())
    throw OptionsError("option frame_ancestors: must not be empty ('none' lets no site frame the lab)");
  for (char c : o.frame_ancestors) {
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == ' ' || c == '\'' || c == ':' || c == '/' ||
                    c == '.' || c == '*' || c == '-' || c == '_';
    if (!ok)
      throw OptionsError("option frame_ancestors = '" + config::excerpt(o.frame_ancestors) +
                         "': only CSP sources separated by spaces ('self', https://lms.example.edu)");
  }
  if (o.max_target_bytes > o.max_header_bytes)
    throw OptionsError("option max_target_bytes must not exceed max_header_bytes");
  if (const std::string why = check_server_id(o.server_id); !o.server_id.empty() && !why.empty())
    throw OptionsError("option server_id = '" + config::excerpt(o.server_id) + "': " + why);
  if (!o.internal_url.empty() && !parse_internal_url(o.internal_url))
    throw OptionsError("option internal_url = '" + config::excerpt(o.internal_url) +
                       "': must be http://host:port (the address the other servers reach this one at)");
}

}  // namespace

HashCost ServerOptions::hash_cost() const {
  if (password_cost == "minimal") return HashCost::minimal;
  if (password_cost == "moderate") return HashCost::moderate;
  return HashCost::interactive;
}

std::vector<OptionInfo> option_table() {
  std::vector<OptionInfo> out;
  for (const auto& f : fields()) out.push_back(f.info);
  return out;
}

void apply_config_text(ServerOptions& o, std::string_view text, const std::string& name) {
  nlohmann::json j;
  try {
    j = config::parse_json_text(text);
  } catch (const config::JsonTextError& e) {
    throw OptionsError("config file '" + name + "' is not valid JSON: " + e.what());
  }
  if (!j.is_object()) throw OptionsError("config file '" + name + "' must hold a JSON object");
  for (const auto& [key, value] : j.items()) {
    const Field* f = find(key);
    if (!f) throw OptionsError("config file '" + name + "': unknown option '" + config::excerpt(key) + "'");
    if (!value.is_string() && !value.is_number() && !value.is_boolean())
      throw OptionsError("config file '" + name + "': option " + key + " must be a string, a number or true/false");
    f->set(o, value.is_string() ? value.get<std::string>() : value.dump());
  }
}

void check_server_options(const ServerOptions& o) { check(o); }

ServerOptions parse_server_options(const std::vector<std::string>& args,
                                   const std::map<std::string, std::string>& environment, bool* help) {
  ServerOptions o;
  if (help) *help = false;
  // command-line pairs first collected, so that --config is known before the file is read
  std::vector<std::pair<std::string, std::string>> cli;
  std::string config_file;
  if (auto it = environment.find("MAGLEV_CONFIG"); it != environment.end()) config_file = it->second;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a == "--help" || a == "-h") {
      if (help) *help = true;
      continue;
    }
    if (a.rfind("--", 0) != 0) throw OptionsError("unexpected argument '" + a + "' (options start with --)");
    std::string name = a.substr(2), value;
    if (auto eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
    } else {
      if (i + 1 >= args.size()) throw OptionsError("option --" + name + " needs a value");
      value = args[++i];
    }
    for (char& c : name)
      if (c == '-') c = '_';
    if (name == "config") {
      config_file = value;
      continue;
    }
    if (!find(name)) throw OptionsError("unknown option --" + name + " (see maglev-lab serve --help)");
    cli.emplace_back(name, value);
  }
  if (!config_file.empty()) {
    std::ifstream in(config_file);
    if (!in) throw OptionsError("cannot open the config file '" + config_file + "'");
    std::stringstream text;
    text << in.rdbuf();
    apply_config_text(o, text.str(), config_file);
  }
  for (const auto& f : fields()) {
    if (auto it = environment.find("MAGLEV_" + upper(f.info.name)); it != environment.end())
      f.set(o, it->second);
  }
  for (const auto& [name, value] : cli) find(name)->set(o, value);
  check(o);
  return o;
}

std::string options_help() {
  std::ostringstream os;
  os << "usage: maglev-lab serve [--config FILE.json] [--option value ...]\n\n"
        "Runs the lab server. Each option can also be given in the JSON config file (key as\n"
        "below) or as the environment variable MAGLEV_<OPTION> (upper case); the command line\n"
        "wins over the environment, which wins over the file.\n\noptions:\n";
  for (const auto& f : fields()) {
    std::string flag = f.info.name;
    for (char& c : flag)
      if (c == '_') c = '-';
    os << "  --" << flag << " (default " << (f.info.default_text.empty() ? "\"\"" : f.info.default_text)
       << ")\n      " << f.info.description << "\n";
  }
  return os.str();
}

}  // namespace maglev::server
