// Load generator for the lab server (a client program: it does not link the server library).
//
// For each level N of --sessions it creates N real-time sessions (not started), opens one
// WebSocket viewer per session on one asynchronous io_context (one network thread), waits for
// every viewer's hello, starts the sessions one after the other over one keep-alive HTTP
// connection, reads every frame until the server closes each stream after the "stopped" event,
// then reads each session's late_ticks and the server's /metrics. It prints one table row per N:
//
//   samples expected / received / lost (gaps) / duplicated, late ticks (sum over the sessions,
//   and the server counter), frames dropped (sum of the per-viewer counters in the MLF1 headers,
//   and the server counter), frame lateness p50 / p99 / max, the server's CPU use (--server-pid).
//
// Frame lateness = arrival wall time - (session start + (first_sample + rows) * Ts): how long
// after its newest sample was due a frame arrived. "Session start" is the time the start request
// was sent (the server sets its time origin while it handles the request, so this is an upper
// bound of the lateness by at most the start request's round trip, which is reported too).
//
//   load_generator --port 8080 --user instructor --password PW --sessions 50,100,200,500
//                  --duration 20 --document examples/quanser_cori_steps.json --server-pid PID
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using nlohmann::json;
using steady = std::chrono::steady_clock;

double seconds_between(steady::time_point a, steady::time_point b) { return std::chrono::duration<double>(b - a).count(); }

// ------------------------------------------------------------------------------------------ options
struct Options {
  std::string host = "127.0.0.1";
  unsigned short port = 0;
  std::string user, password, token;
  std::vector<int> levels = {50};
  double duration_s = 20.0;
  std::string document_path;
  long server_pid = 0;
  int connect_concurrency = 64;
  double pause_s = 2.0;       // between levels, after the store queue drained
  std::string markdown_out;   // also write the table here (rewritten after each level)
};

[[noreturn]] void usage(const char* why) {
  std::fprintf(stderr,
               "load_generator: %s\n"
               "usage: load_generator --port P [--host H] (--user U --password PW | --token T)\n"
               "       [--sessions 50,100,200,500] [--duration S] --document FILE [--server-pid PID]\n"
               "       [--connect-concurrency K] [--pause S] [--markdown FILE]\n",
               why);
  std::exit(2);
}

Options parse_options(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) usage(("missing value after " + a).c_str());
      return argv[++i];
    };
    if (a == "--host") o.host = value();
    else if (a == "--port") o.port = static_cast<unsigned short>(std::stoi(value()));
    else if (a == "--user") o.user = value();
    else if (a == "--password") o.password = value();
    else if (a == "--token") o.token = value();
    else if (a == "--sessions") {
      o.levels.clear();
      std::stringstream ss(value());
      for (std::string x; std::getline(ss, x, ',');)
        if (!x.empty()) o.levels.push_back(std::stoi(x));
    } else if (a == "--duration") o.duration_s = std::stod(value());
    else if (a == "--document") o.document_path = value();
    else if (a == "--server-pid") o.server_pid = std::stol(value());
    else if (a == "--connect-concurrency") o.connect_concurrency = std::max(1, std::stoi(value()));
    else if (a == "--pause") o.pause_s = std::stod(value());
    else if (a == "--markdown") o.markdown_out = value();
    else if (a == "--help" || a == "-h") usage("help");
    else usage(("unknown option " + a).c_str());
  }
  if (o.port == 0) usage("--port is required");
  if (o.document_path.empty()) usage("--document is required");
  if (o.token.empty() && (o.user.empty() || o.password.empty())) usage("--token or --user and --password are required");
  if (o.levels.empty()) usage("--sessions is empty");
  return o;
}

// ------------------------------------------------------------------------------------------ /proc
// CPU time (s) of a process or of one of its threads: utime + stime of /proc/.../stat.
std::optional<double> proc_cpu_s(const std::string& stat_path, std::string* comm = nullptr) {
  std::ifstream f(stat_path);
  std::string line;
  if (!std::getline(f, line)) return std::nullopt;
  const auto open = line.find('('), close = line.rfind(')');
  if (open == std::string::npos || close == std::string::npos) return std::nullopt;
  if (comm) *comm = line.substr(open + 1, close - open - 1);
  std::stringstream ss(line.substr(close + 2));
  std::vector<std::string> fields;
  for (std::string x; ss >> x;) fields.push_back(x);
  // fields[0] is field 3 (state); utime is field 14, stime field 15
  if (fields.size() < 13) return std::nullopt;
  const double hz = static_cast<double>(sysconf(_SC_CLK_TCK));
  return (std::stod(fields[11]) + std::stod(fields[12])) / hz;
}

std::map<long, std::pair<std::string, double>> thread_cpu(long pid) {
  std::map<long, std::pair<std::string, double>> out;
  const std::string dir = "/proc/" + std::to_string(pid) + "/task";
  // no <filesystem> iteration needed: /proc/PID/task lists numeric names
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    std::string comm;
    if (auto cpu = proc_cpu_s(e.path().string() + "/stat", &comm)) out[std::stol(name)] = {comm, *cpu};
  }
  return out;
}

// Busy and total jiffies of all CPUs (/proc/stat).
std::pair<double, double> machine_jiffies() {
  std::ifstream f("/proc/stat");
  std::string cpu;
  f >> cpu;
  double v[10] = {};
  for (double& x : v) f >> x;
  const double idle = v[3] + v[4];
  double total = 0;
  for (int i = 0; i < 8; ++i) total += v[i];
  return {total - idle, total};
}

// ------------------------------------------------------------------------------------------ HTTP
struct Reply {
  int status = 0;
  std::string body;
  json js() const { return json::parse(body, nullptr, false); }
};

// A synchronous HTTP/1.1 client on one keep-alive connection (reconnects when the server closed it).
class HttpClient {
 public:
  HttpClient(std::string host, unsigned short port) : host_(std::move(host)), port_(port) {}
  std::string bearer;

  Reply request(http::verb method, const std::string& target, const std::string& body = "") {
    for (int attempt = 0;; ++attempt) {
      const bool fresh = !stream_ || seconds_between(last_use_, steady::now()) > 20.0;
      if (fresh) connect();
      try {
        http::request<http::string_body> req{method, target, 11};
        req.set(http::field::host, host_ + ":" + std::to_string(port_));
        req.keep_alive(true);
        if (!bearer.empty()) req.set(http::field::authorization, "Bearer " + bearer);
        if (!body.empty() || method == http::verb::post) {
          req.set(http::field::content_type, "application/json");
          req.body() = body;
          req.prepare_payload();
        }
        http::write(*stream_, req);
        http::response_parser<http::string_body> parser;
        parser.body_limit(1ull << 30);
        http::read(*stream_, buffer_, parser);
        auto res = parser.release();
        last_use_ = steady::now();
        Reply r{static_cast<int>(res.result_int()), res.body()};
        if (!res.keep_alive()) stream_.reset();
        return r;
      } catch (const beast::system_error&) {
        stream_.reset();
        // A kept-alive connection the server closed: retry once on a new one (not a fresh one).
        if (fresh || attempt > 0) throw;
      }
    }
  }
  Reply get(const std::string& t) { return request(http::verb::get, t); }
  Reply post(const std::string& t, const json& body) { return request(http::verb::post, t, body.dump()); }
  Reply post(const std::string& t) { return request(http::verb::post, t, ""); }

 private:
  void connect() {
    stream_.emplace(ioc_);
    buffer_.clear();
    tcp::resolver resolver(ioc_);
    stream_->connect(resolver.resolve(host_, std::to_string(port_)));
    stream_->socket().set_option(tcp::no_delay(true));
    last_use_ = steady::now();
  }
  std::string host_;
  unsigned short port_;
  net::io_context ioc_;
  std::optional<beast::tcp_stream> stream_;
  beast::flat_buffer buffer_;
  steady::time_point last_use_{};
};

Reply expect(Reply r, int status, const std::string& what) {
  if (r.status != status)
    throw std::runtime_error(what + ": HTTP " + std::to_string(r.status) + " " + r.body.substr(0, 300));
  return r;
}

// Prometheus text: value of an unlabelled metric.
double metric(const std::string& text, const std::string& name) {
  std::stringstream ss(text);
  for (std::string line; std::getline(ss, line);) {
    if (line.rfind(name + " ", 0) == 0) return std::stod(line.substr(name.size() + 1));
  }
  return std::nan("");
}

// ------------------------------------------------------------------------------------------ viewer
struct FrameArrival {
  steady::time_point at;
  std::uint64_t end_sample;   // first_sample + rows
};

// Everything one viewer saw. Written only by the io thread; read after the io thread finished
// with it (atomics for the counters the main thread polls).
struct ViewerState {
  std::string session_id;
  std::int64_t run_id = 0;
  std::string target;
  bool hello = false;
  double Ts = 0.0;
  std::uint64_t samples_total = 0;
  std::uint64_t next_sample = 0;     // first sample not yet received
  std::uint64_t received = 0;        // rows received, duplicates excluded
  std::uint64_t lost = 0;            // samples skipped by a gap
  std::uint64_t duplicated = 0;      // rows received twice (or out of order)
  std::uint64_t frames = 0;
  std::uint32_t dropped_header = 0;  // last per-viewer dropped counter of the MLF1 headers
  std::uint64_t bad_frames = 0;      // wrong magic or size
  std::uint64_t bad_values = 0;      // time column disagrees with the sample index
  int time_column = -1;
  bool started_event = false, stopped_event = false, frame_after_stop = false;
  std::string outcome;
  bool closed = false;
  std::string error;
  std::vector<FrameArrival> arrivals;
  // set by the main thread before any frame can arrive (the session is started after)
  steady::time_point start_sent{}, start_done{};
};

struct Shared {
  std::atomic<int> hellos{0};
  std::atomic<int> finished{0};     // closed (normally or not)
  std::atomic<int> failed{0};
};

class WsViewer : public std::enable_shared_from_this<WsViewer> {
 public:
  WsViewer(net::io_context& ioc, tcp::endpoint ep, std::string host, std::string token, ViewerState& st, Shared& sh,
           std::function<void()> on_connected)
      : ws_(ioc), ep_(ep), host_(std::move(host)), token_(std::move(token)), st_(st), sh_(sh),
        on_connected_(std::move(on_connected)) {}

  void run() {
    beast::get_lowest_layer(ws_).expires_after(std::chrono::seconds(30));
    beast::get_lowest_layer(ws_).async_connect(ep_, beast::bind_front_handler(&WsViewer::on_connect, shared_from_this()));
  }
  void cancel() {
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().close(ec);
  }

 private:
  void on_connect(beast::error_code ec) {
    if (ec) return fail("connect", ec);
    beast::get_lowest_layer(ws_).expires_never();
    beast::get_lowest_layer(ws_).socket().set_option(tcp::no_delay(true));
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::client));
    ws_.read_message_max(64u << 20);
    ws_.set_option(websocket::stream_base::decorator(
        [t = token_](websocket::request_type& req) { req.set(http::field::authorization, "Bearer " + t); }));
    ws_.async_handshake(host_, st_.target, beast::bind_front_handler(&WsViewer::on_handshake, shared_from_this()));
  }

  void on_handshake(beast::error_code ec) {
    if (on_connected_) {
      auto f = std::move(on_connected_);
      on_connected_ = nullptr;
      f();
    }
    if (ec) return fail("handshake", ec);
    do_read();
  }

  void do_read() { ws_.async_read(buf_, beast::bind_front_handler(&WsViewer::on_read, shared_from_this())); }

  void on_read(beast::error_code ec, std::size_t) {
    const auto now = steady::now();
    if (ec) {
      if (ec == websocket::error::closed) {
        st_.closed = true;
        ++sh_.finished;
        return;
      }
      return fail("read", ec);
    }
    const auto data = buf_.cdata();
    const char* p = static_cast<const char*>(data.data());
    const std::size_t n = data.size();
    if (ws_.got_text()) {
      on_text(std::string_view(p, n));
    } else {
      on_frame(p, n, now);
    }
    buf_.consume(buf_.size());
    do_read();
  }

  void on_text(std::string_view text) {
    json m = json::parse(text, nullptr, false);
    if (!m.is_object()) return;
    const std::string type = m.value("type", "");
    if (type == "hello") {
      st_.hello = true;
      st_.Ts = m.value("sample_time_s", 0.0);
      st_.samples_total = m.value("samples_total", std::uint64_t{0});
      st_.next_sample = m.value("next_sample", std::uint64_t{0});
      if (m.contains("columns") && m["columns"].is_array() && !m["columns"].empty()) {
        const std::string c0 = m["columns"][0].get<std::string>();
        if (c0 == "t" || c0 == "t_s" || c0 == "time_s") st_.time_column = 0;
      }
      ++sh_.hellos;
    } else if (type == "events" && m["events"].is_array()) {
      for (const auto& e : m["events"]) {
        const std::string ev = e.value("event", "");
        if (ev == "started") st_.started_event = true;
        if (ev == "stopped") {
          st_.stopped_event = true;
          st_.outcome = e.value("outcome", "");
        }
      }
    }
  }

  void on_frame(const char* p, std::size_t n, steady::time_point now) {
    if (n < 24) {
      ++st_.bad_frames;
      return;
    }
    std::uint32_t magic, cols, rows, dropped;
    std::uint64_t first;
    std::memcpy(&magic, p, 4);
    std::memcpy(&cols, p + 4, 4);
    std::memcpy(&first, p + 8, 8);
    std::memcpy(&rows, p + 16, 4);
    std::memcpy(&dropped, p + 20, 4);
    if (magic != 0x31464C4Du || n != 24u + std::size_t{rows} * cols * 8) {
      ++st_.bad_frames;
      return;
    }
    ++st_.frames;
    if (st_.stopped_event) st_.frame_after_stop = true;   // normal: the last frame follows "stopped"
    st_.dropped_header = dropped;
    const std::uint64_t end = first + rows;
    if (first > st_.next_sample) {
      st_.lost += first - st_.next_sample;
    } else if (first < st_.next_sample) {
      st_.duplicated += std::min<std::uint64_t>(st_.next_sample, end) - first;
    }
    if (end > st_.next_sample) {
      st_.received += end - std::max(first, st_.next_sample);
      st_.next_sample = end;
    }
    if (st_.time_column == 0 && rows > 0 && cols > 0 && st_.Ts > 0) {
      double t_first, t_last;
      std::memcpy(&t_first, p + 24, 8);
      std::memcpy(&t_last, p + 24 + (std::size_t{rows} - 1) * cols * 8, 8);
      const double tol = 1e-6;
      if (std::abs(t_first - static_cast<double>(first) * st_.Ts) > tol ||
          std::abs(t_last - static_cast<double>(end - 1) * st_.Ts) > tol)
        ++st_.bad_values;
    }
    st_.arrivals.push_back({now, end});
  }

  void fail(const char* where, beast::error_code ec) {
    if (on_connected_) {
      auto f = std::move(on_connected_);
      on_connected_ = nullptr;
      f();
    }
    st_.error = std::string(where) + ": " + ec.message();
    st_.closed = true;
    ++sh_.failed;
    ++sh_.finished;
  }

  websocket::stream<beast::tcp_stream> ws_;
  tcp::endpoint ep_;
  std::string host_, token_;
  ViewerState& st_;
  Shared& sh_;
  std::function<void()> on_connected_;
  beast::flat_buffer buf_;
};

// ------------------------------------------------------------------------------------------ a level
struct LevelResult {
  int sessions = 0;
  std::uint64_t expected = 0, received = 0, lost = 0, duplicated = 0;
  std::int64_t late_ticks_sessions = 0;
  double late_ticks_metric = 0;
  std::int64_t dropped_headers = 0;
  double dropped_metric = 0;
  std::uint64_t frames = 0;
  double p50 = 0, p99 = 0, p999 = 0, max = 0;   // ms
  double start_rtt_p50 = 0, start_rtt_max = 0;   // ms
  double start_span_s = 0, create_s = 0, connect_s = 0, run_s = 0, drain_s = 0;
  double server_cpu_pct = -1;   // of one core, over the run
  std::string server_threads;   // busiest threads
  double client_cpu_pct = -1;
  double machine_busy_pct = -1;
  int failures = 0, not_completed = 0, bad = 0;
  std::string notes;
};

double percentile(std::vector<double>& v, double q) {
  if (v.empty()) return std::nan("");
  const auto k = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size()))) - 1;
  const auto idx = std::min(v.size() - 1, k);
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(idx), v.end());
  return v[idx];
}

LevelResult run_level(const Options& o, HttpClient& api, const std::string& token, const json& document, int n) {
  LevelResult r;
  r.sessions = n;
  std::fprintf(stderr, "== level %d sessions: creating\n", n);

  // 1. create the sessions (sequential, one keep-alive connection)
  const auto t_create = steady::now();
  std::vector<ViewerState> st(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    auto rep = expect(api.post("/api/sessions", json{{"experiment", document}, {"start", false}}), 201, "create session");
    const json j = rep.js();
    auto& v = st[static_cast<std::size_t>(i)];
    v.session_id = j.at("id").get<std::string>();
    v.run_id = j.at("run_id").get<std::int64_t>();
    v.target = "/api/sessions/" + v.session_id + "/stream";
  }
  r.create_s = seconds_between(t_create, steady::now());

  // 2. viewers on one io_context, run by one thread
  net::io_context ioc(1);
  auto guard = net::make_work_guard(ioc);
  Shared sh;
  tcp::resolver resolver(ioc);
  const tcp::endpoint ep = *resolver.resolve(o.host, std::to_string(o.port)).begin();
  const std::string host = o.host + ":" + std::to_string(o.port);
  std::vector<std::shared_ptr<WsViewer>> viewers(static_cast<std::size_t>(n));
  int next = 0, inflight = 0;
  std::function<void()> launch_more = [&] {   // io thread only
    while (inflight < o.connect_concurrency && next < n) {
      const auto i = static_cast<std::size_t>(next++);
      ++inflight;
      viewers[i] = std::make_shared<WsViewer>(ioc, ep, host, token, st[i], sh, [&] {
        --inflight;
        net::post(ioc, [&] { launch_more(); });
      });
      viewers[i]->run();
    }
  };
  std::thread io([&] { ioc.run(); });
  const auto t_connect = steady::now();
  net::post(ioc, [&] { launch_more(); });
  while (sh.hellos.load() + sh.failed.load() < n) {
    if (seconds_between(t_connect, steady::now()) > 120) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  r.connect_s = seconds_between(t_connect, steady::now());
  std::fprintf(stderr, "   %d sessions created in %.2f s, %d viewers said hello in %.2f s (%d failed)\n", n, r.create_s,
               sh.hellos.load(), r.connect_s, sh.failed.load());

  // 3. metrics and CPU before
  const std::string m0 = expect(api.get("/metrics"), 200, "metrics").body;
  std::optional<double> cpu0;
  std::map<long, std::pair<std::string, double>> th0;
  if (o.server_pid > 0) {
    cpu0 = proc_cpu_s("/proc/" + std::to_string(o.server_pid) + "/stat");
    th0 = thread_cpu(o.server_pid);
  }
  const auto self0 = proc_cpu_s("/proc/self/stat");
  const auto mach0 = machine_jiffies();

  // 4. start them all
  const auto t_start = steady::now();
  std::vector<double> rtt;
  for (auto& v : st) {
    v.start_sent = steady::now();
    expect(api.post("/api/sessions/" + v.session_id + "/start"), 200, "start session");
    v.start_done = steady::now();
    rtt.push_back(seconds_between(v.start_sent, v.start_done) * 1e3);
  }
  r.start_span_s = seconds_between(t_start, steady::now());
  r.start_rtt_p50 = percentile(rtt, 0.5);
  r.start_rtt_max = *std::max_element(rtt.begin(), rtt.end());
  std::fprintf(stderr, "   started in %.3f s (start round trip p50 %.2f ms, max %.2f ms); running\n", r.start_span_s,
               r.start_rtt_p50, r.start_rtt_max);

  // 5. wait for every stream to close
  const double deadline = o.duration_s + 60.0;
  while (sh.finished.load() < n) {
    if (seconds_between(t_start, steady::now()) > deadline) {
      r.notes += "timeout waiting for streams to close; ";
      net::post(ioc, [&] {
        for (auto& v : viewers)
          if (v) v->cancel();
      });
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  r.run_s = seconds_between(t_start, steady::now());
  guard.reset();
  io.join();
  viewers.clear();

  // 6. CPU and metrics after
  const auto mach1 = machine_jiffies();
  const auto self1 = proc_cpu_s("/proc/self/stat");
  if (self0 && self1) r.client_cpu_pct = 100.0 * (*self1 - *self0) / r.run_s;
  if (mach1.second > mach0.second) r.machine_busy_pct = 100.0 * (mach1.first - mach0.first) / (mach1.second - mach0.second);
  if (cpu0) {
    if (auto cpu1 = proc_cpu_s("/proc/" + std::to_string(o.server_pid) + "/stat"))
      r.server_cpu_pct = 100.0 * (*cpu1 - *cpu0) / r.run_s;
    auto th1 = thread_cpu(o.server_pid);
    std::vector<std::pair<double, std::string>> busy;
    for (const auto& [tid, nc] : th1) {
      const double before = th0.count(tid) ? th0[tid].second : 0.0;
      busy.push_back({100.0 * (nc.second - before) / r.run_s, nc.first});
    }
    std::sort(busy.rbegin(), busy.rend());
    for (std::size_t i = 0; i < busy.size() && i < 4; ++i) {
      char b[96];
      std::snprintf(b, sizeof b, "%s%s %.0f%%", i ? ", " : "", busy[i].second.c_str(), busy[i].first);
      r.server_threads += b;
    }
  }

  // 7. per-session results
  std::vector<double> late;
  std::vector<double> late_by_second;   // worst lateness of the frames whose newest sample is in second k
  for (auto& v : st) {
    r.expected += v.samples_total;
    r.received += v.received;
    r.lost += v.lost + (v.samples_total > v.next_sample ? v.samples_total - v.next_sample : 0);
    r.duplicated += v.duplicated;
    r.dropped_headers += v.dropped_header;
    r.frames += v.frames;
    r.bad += static_cast<int>(v.bad_frames + v.bad_values);
    if (!v.error.empty()) {
      ++r.failures;
      if (r.failures <= 3) r.notes += "viewer " + v.session_id.substr(0, 6) + " " + v.error + "; ";
    }
    if (!v.stopped_event || v.outcome != "completed") ++r.not_completed;
    for (const auto& a : v.arrivals) {
      const auto due = v.start_sent + std::chrono::duration_cast<steady::duration>(
                                          std::chrono::duration<double>(static_cast<double>(a.end_sample) * v.Ts));
      const double ms = seconds_between(due, a.at) * 1e3;
      late.push_back(ms);
      const auto k = static_cast<std::size_t>(static_cast<double>(a.end_sample) * v.Ts);
      if (late_by_second.size() <= k) late_by_second.resize(k + 1, 0.0);
      late_by_second[k] = std::max(late_by_second[k], ms);
    }
  }
  std::fprintf(stderr, "   worst frame lateness (ms) by second of session time:");
  for (double x : late_by_second) std::fprintf(stderr, " %.0f", x);
  std::fprintf(stderr, "\n");
  if (!late.empty()) {
    r.max = *std::max_element(late.begin(), late.end());
    r.p50 = percentile(late, 0.50);
    r.p99 = percentile(late, 0.99);
    r.p999 = percentile(late, 0.999);
  }
  for (auto& v : st) {
    auto rep = api.get("/api/sessions/" + v.session_id);
    if (rep.status == 200) {
      r.late_ticks_sessions += rep.js().value("late_ticks", std::int64_t{0});
    } else {
      auto run = api.get("/api/runs/" + std::to_string(v.run_id));
      if (run.status == 200) r.late_ticks_sessions += run.js().value("late_ticks", std::int64_t{0});
    }
  }
  const std::string m1 = expect(api.get("/metrics"), 200, "metrics").body;
  r.late_ticks_metric = metric(m1, "maglev_late_ticks_total") - metric(m0, "maglev_late_ticks_total");
  r.dropped_metric = metric(m1, "maglev_frames_dropped_total") - metric(m0, "maglev_frames_dropped_total");

  // 8. let the store writer catch up before the next level
  const auto t_drain = steady::now();
  for (;;) {
    const std::string m = expect(api.get("/metrics"), 200, "metrics").body;
    if (metric(m, "maglev_store_queue") <= 0 || seconds_between(t_drain, steady::now()) > 300) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  r.drain_s = seconds_between(t_drain, steady::now());
  std::fprintf(stderr,
               "   done in %.1f s: %llu/%llu samples, lost %llu, dup %llu, late ticks %lld (metric %.0f), dropped %lld "
               "(metric %.0f), lateness p50 %.2f p99 %.2f p99.9 %.2f max %.2f ms, server CPU %.0f%% [%s], "
               "store drained %.1f s after\n",
               r.run_s, static_cast<unsigned long long>(r.received), static_cast<unsigned long long>(r.expected),
               static_cast<unsigned long long>(r.lost), static_cast<unsigned long long>(r.duplicated),
               static_cast<long long>(r.late_ticks_sessions), r.late_ticks_metric, static_cast<long long>(r.dropped_headers),
               r.dropped_metric, r.p50, r.p99, r.p999, r.max, r.server_cpu_pct, r.server_threads.c_str(), r.drain_s);
  return r;
}

std::string table(const std::vector<LevelResult>& rs) {
  std::ostringstream os;
  os << "| sessions | samples expected | samples received | lost | dup | late ticks (sessions / metric) | frames | "
        "frames dropped (headers / metric) | lateness p50 / p99 / p99.9 / max (ms) | start span (s), start RTT p50 / max (ms) | "
        "server CPU (% of a core) [busiest threads] | client CPU | machine busy | store drain (s) | notes |\n";
  os << "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---|\n";
  char b[1024];
  for (const auto& r : rs) {
    std::snprintf(b, sizeof b,
                  "| %d | %llu | %llu | %llu | %llu | %lld / %.0f | %llu | %lld / %.0f | %.2f / %.2f / %.2f / %.2f | %.2f, "
                  "%.2f / %.2f | %.0f [%s] | %.0f%% | %.0f%% | %.1f | %s%s%s%s |\n",
                  r.sessions, static_cast<unsigned long long>(r.expected), static_cast<unsigned long long>(r.received),
                  static_cast<unsigned long long>(r.lost), static_cast<unsigned long long>(r.duplicated),
                  static_cast<long long>(r.late_ticks_sessions), r.late_ticks_metric,
                  static_cast<unsigned long long>(r.frames), static_cast<long long>(r.dropped_headers), r.dropped_metric,
                  r.p50, r.p99, r.p999, r.max, r.start_span_s, r.start_rtt_p50, r.start_rtt_max, r.server_cpu_pct,
                  r.server_threads.c_str(), r.client_cpu_pct, r.machine_busy_pct, r.drain_s,
                  r.failures ? ("viewer failures " + std::to_string(r.failures) + "; ").c_str() : "",
                  r.not_completed ? ("not completed " + std::to_string(r.not_completed) + "; ").c_str() : "",
                  r.bad ? ("bad frames/values " + std::to_string(r.bad) + "; ").c_str() : "", r.notes.c_str());
    os << b;
  }
  return os.str();
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const Options o = parse_options(argc, argv);
    // every viewer is a socket: raise the soft descriptor limit to the hard one
    rlimit rl{};
    if (getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur < rl.rlim_max) {
      rl.rlim_cur = rl.rlim_max;
      setrlimit(RLIMIT_NOFILE, &rl);
    }
    std::ifstream f(o.document_path);
    if (!f) throw std::runtime_error("cannot read " + o.document_path);
    json document = json::parse(f);
    document["duration_s"] = o.duration_s;

    HttpClient api(o.host, o.port);
    std::string token = o.token;
    if (token.empty()) {
      auto rep = expect(api.post("/api/tokens", json{{"username", o.user}, {"password", o.password}}), 201, "create token");
      token = rep.js().at("token").get<std::string>();
    }
    api.bearer = token;
    std::fprintf(stderr, "load_generator: %s:%u, %g s sessions of %s (Ts %g s)\n", o.host.c_str(), o.port, o.duration_s,
                 o.document_path.c_str(), document.value("sample_time_s", 0.0));

    std::vector<LevelResult> results;
    for (std::size_t i = 0; i < o.levels.size(); ++i) {
      if (i > 0) std::this_thread::sleep_for(std::chrono::duration<double>(o.pause_s));
      results.push_back(run_level(o, api, token, document, o.levels[i]));
      if (!o.markdown_out.empty()) {   // the table so far, after each level
        std::ofstream md(o.markdown_out, std::ios::trunc);
        md << table(results);
      }
    }
    std::cout << table(results) << std::flush;
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "load_generator: %s\n", e.what());
    return 1;
  }
}
