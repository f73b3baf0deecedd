// The rig station's runner: its rigs' threads, the sessions they run, the spool (station_runner.h).
#include "maglev/server/station_runner.h"

#include "maglev/config/json_text.h"
#include "maglev/rig/rig_device.h"
#include "maglev/server/live_run.h"
#include "maglev/server/station_link.h"
#include "maglev/sim/simulated_rig.h"
#include "sqlite.h"
#include "thread_name.h"

#include <fcntl.h>
#include <pthread.h>
#include <sched.h>
#include <sys/file.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cerrno>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <deque>
#include <mutex>
#include <optional>
#include <set>
#include <thread>

namespace maglev::server {

using nlohmann::json;
using clock_type = std::chrono::steady_clock;

namespace {

std::string firmware_text(const rig::RigHello& h) {
  return std::to_string(h.fw_major) + "." + std::to_string(h.fw_minor) + "." + std::to_string(h.fw_patch);
}

// The most samples one chunk holds (a long stall of the spool thread does not make a chunk the
// server refuses).
constexpr long kChunkMax = 1000;

}  // namespace

struct StationRunner::Impl {
  struct Rig {
    struct Start {
      std::int64_t run = 0;
      std::string session;
      json document;
    };
    rig::RigConfig config;
    rig::RigDevice device;
    mutable std::mutex mutex;   // everything below but the thread
    std::optional<Start> start;
    std::int64_t run = 0;       // the run it is running (or about to)
    std::optional<std::string> stop;
    std::deque<std::pair<std::int64_t, json>> changes;
    json latency;               // of its last run
    std::string reported;       // the state last told to the server
    std::thread thread;
    explicit Rig(rig::RigConfig c) : config(std::move(c)), device(config) {}
  };

  StationRunnerOptions o;
  std::vector<std::unique_ptr<Rig>> rigs;
  std::atomic<bool> stopping{false};
  std::string stop_reason = "the rig station shut down";   // set before stopping
  std::atomic<bool> up{false};
  std::atomic<std::int64_t> down_since_us{0};   // steady clock, when the link went down
  std::atomic<std::int64_t> heard_us{0};        // steady clock, the last frame from the server

  // The spool: written and read by the spool thread only (after the constructor).
  std::unique_ptr<sqlite::Database> db;
  int lock_fd = -1;   // the spool's lock file, held while the runner lives
  ~Impl() {
    if (lock_fd >= 0) ::close(lock_fd);
  }
  std::int64_t next_seq = 1;
  std::atomic<std::int64_t> spooled{0};
  mutable std::mutex spool_mutex;   // the members below
  std::condition_variable spool_cv;
  // A message to spool; a chunk's rows go as raw bytes, encoded (base64) by the spool thread so
  // that the rig's thread, which answers the rig's next sample, does not spend its time on it.
  struct Pending {
    json message;
    std::vector<unsigned char> rows;
  };
  std::deque<Pending> pending;      // messages to spool, in order
  // Past this many messages waiting for the spool's disk (a full or stalled disk), runs end: the
  // station never holds more of a run than it can keep.
  static constexpr std::size_t kMaxPending = 20000;
  std::atomic<bool> behind{false};
  std::vector<std::int64_t> acks;
  Send send;                        // the link, while up
  bool resend = false;              // a new link: send every unacknowledged message again
  bool rigs_dirty = true;
  bool spool_stop = false;
  std::set<std::int64_t> runs_seen;   // runs started here in this process (a repeated start is ignored)
  std::thread spool_thread;
  // spool thread only
  std::int64_t sent_through = 0;
  std::set<std::int64_t> inflight;

  void log(const std::string& line) const {
    if (o.log) o.log(line);
    else std::fprintf(stderr, "maglev-lab rig-station: %s\n", line.c_str());
  }

  static std::int64_t now_us() {
    return std::chrono::duration_cast<std::chrono::microseconds>(clock_type::now().time_since_epoch()).count();
  }

  // ---- the spool
  void open_spool() {
    // ":memory:": a spool that lives as long as the process (a lab server's own rigs on a
    // database in memory, in tests).
    const bool in_memory = o.spool == ":memory:";
    if (!in_memory) {
      if (o.spool.has_parent_path()) std::filesystem::create_directories(o.spool.parent_path());
      // One station per spool: a lock file held while the station runs (released when the
      // process ends, however it ends), so that a second station given the same file stops here
      // instead of sending the first one's messages.
      const std::string lock_path = o.spool.string() + ".lock";
      lock_fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
      if (lock_fd < 0) throw std::runtime_error("cannot open " + lock_path + ": " + std::strerror(errno));
      if (flock(lock_fd, LOCK_EX | LOCK_NB) != 0) {
        ::close(lock_fd);
        lock_fd = -1;
        throw std::runtime_error("it is in use by another rig station (" + lock_path + " is locked)");
      }
    }
    db = std::make_unique<sqlite::Database>(o.spool.string(), SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX);
    if (!in_memory) {
      db->exec("PRAGMA journal_mode = WAL", "the spool's journal mode");
      db->exec("PRAGMA synchronous = NORMAL", "the spool's sync mode");
    }
    // outbox: every message about a run, until the server acknowledges its seq. runs: the runs
    // started here whose end the server has not acknowledged yet.
    db->exec("CREATE TABLE IF NOT EXISTS outbox (seq INTEGER PRIMARY KEY, run INTEGER NOT NULL, kind TEXT NOT NULL, "
             "samples_to INTEGER NOT NULL DEFAULT 0, body TEXT NOT NULL)",
             "the spool's outbox");
    db->exec("CREATE TABLE IF NOT EXISTS runs (run INTEGER PRIMARY KEY)", "the spool's runs");
    const auto [max_seq, count] = db->row<std::int64_t, std::int64_t>("SELECT coalesce(max(seq), 0), count(*) FROM outbox");
    next_seq = max_seq + 1;
    spooled = count;
    if (count > 0) log("the spool holds " + std::to_string(count) + " message(s) not yet acknowledged: they go up first");
    // A run the station was running when it stopped (killed, powered off): its rows up to the last
    // one spooled are kept, and its end says so. The rig's firmware watchdog made it safe.
    auto st = db->prepare(
        "SELECT r.run, (SELECT coalesce(max(samples_to), 0) FROM outbox o WHERE o.run = r.run) FROM runs r "
        "WHERE NOT EXISTS (SELECT 1 FROM outbox o WHERE o.run = r.run AND o.kind = 'ended')");
    std::vector<std::pair<std::int64_t, std::int64_t>> cut_short;
    st.each([&](const sqlite::Statement& row) { cut_short.emplace_back(row.int64(0), row.int64(1)); });
    for (const auto& [run, samples] : cut_short) {
      log("run " + std::to_string(run) + " was live when the station stopped: its end goes up as a fault");
      spool({{"type", "ended"}, {"run", run}, {"outcome", "fault"},
             {"reason", "the rig station stopped while the run was live (its rig's watchdog made it safe); the samples "
                        "it had spooled are kept"},
             {"samples", samples}, {"metrics", nullptr}});
    }
  }

  void spool(json message, std::vector<unsigned char> rows = {}) {
    std::lock_guard lock(spool_mutex);
    pending.push_back({std::move(message), std::move(rows)});
    if (pending.size() > kMaxPending) behind = true;   // the runs end (their end is still queued)
    spool_cv.notify_all();
  }

  void mark_rigs_dirty() {
    std::lock_guard lock(spool_mutex);
    rigs_dirty = true;
    spool_cv.notify_all();
  }

  void spool_loop() {
    name_this_thread("station-spool");
    for (;;) {
      std::deque<Pending> batch;
      std::vector<std::int64_t> acked;
      Send link;
      bool again = false, dirty = false, ending = false;
      {
        std::unique_lock lock(spool_mutex);
        spool_cv.wait_for(lock, std::chrono::milliseconds(200), [&] {
          return spool_stop || !pending.empty() || !acks.empty() || (send && (resend || rigs_dirty));
        });
        batch.swap(pending);
        acked.swap(acks);
        link = send;
        again = resend;
        resend = false;
        dirty = link && rigs_dirty;
        if (dirty) rigs_dirty = false;
        ending = spool_stop;
      }
      try {   // the new messages first: they are the data
        if (!batch.empty()) {
          sqlite::Transaction tx(*db);
          for (auto& p : batch) {
            json& m = p.message;
            if (!p.rows.empty()) {
              m["data"] = to_base64(p.rows);
              p.rows.clear();
            }
            m["seq"] = next_seq;
            const std::int64_t run = m.value("run", std::int64_t{0});
            const std::string kind = m.value("type", "");
            const std::int64_t to = kind == "chunk" ? m.value("first", std::int64_t{0}) + m.value("count", std::int64_t{0})
                                                    : kind == "ended" ? m.value("samples", std::int64_t{0}) : 0;
            db->run("INSERT INTO outbox (seq, run, kind, samples_to, body) VALUES (?, ?, ?, ?, ?)", next_seq, run, kind, to,
                    m.dump());
            if (kind == "started") db->run("INSERT OR IGNORE INTO runs (run) VALUES (?)", run);
            ++next_seq;
          }
          tx.commit();
          spooled += static_cast<std::int64_t>(batch.size());
          {
            std::lock_guard lock(spool_mutex);
            if (pending.size() < kMaxPending / 2) behind = false;
          }
        }
      } catch (const std::exception& e) {
        // A spool that cannot be written (a full disk): say so; the messages stay in memory and
        // are tried again with the next batch.
        log(std::string("the spool could not be written: ") + e.what());
        {
          std::lock_guard lock(spool_mutex);   // not held while waiting: the rig threads spool on
          for (auto it = batch.rbegin(); it != batch.rend(); ++it) {
            it->message.erase("seq");
            pending.push_front(std::move(*it));
          }
          for (auto seq : acked) acks.push_back(seq);
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(200));
        continue;
      }
      for (auto seq : acked) {
        try {
          // the server has stored its run's end: the run is done here
          db->run("DELETE FROM runs WHERE run IN (SELECT run FROM outbox WHERE seq = ? AND kind = 'ended')", seq);
          if (db->run("DELETE FROM outbox WHERE seq = ?", seq) > 0) --spooled;
        } catch (const std::exception& e) {
          // kept: sent again after the next reconnect, which the server takes as done
          log(std::string("an acknowledged message could not be deleted from the spool: ") + e.what());
        }
        inflight.erase(seq);
      }
      if (again) {
        sent_through = 0;
        inflight.clear();
      }
      if (link) try {
        if (dirty) link(rigs_message().dump());
        if (inflight.size() < o.window) {
          auto st = db->prepare("SELECT seq, body FROM outbox WHERE seq > ? ORDER BY seq LIMIT ?");
          st.bind_all(sent_through, static_cast<std::int64_t>(o.window - inflight.size()));
          st.each([&](const sqlite::Statement& row) {
            const std::int64_t seq = row.int64(0);
            link(row.text(1));
            inflight.insert(seq);
            sent_through = seq;
          });
        }
      } catch (const std::exception& e) {
        log(std::string("sending to the lab server: ") + e.what());
      }
      if (ending) {
        std::lock_guard lock(spool_mutex);
        if (pending.empty()) return;
      }
    }
  }

  // ---- the rigs
  json rig_state(const Rig& r) const {
    const auto hello = r.device.hello();
    std::int64_t run = 0;
    {
      std::lock_guard lock(r.mutex);
      run = r.run;
    }
    const bool online = r.device.configured();
    return {{"id", r.config.id},
            {"preset", r.config.preset},
            {"state", !online ? "offline" : run != 0 ? "busy" : "online"},
            {"reason", online ? "" : r.device.state_reason()},
            {"firmware", hello ? firmware_text(*hello) : ""},
            {"sample_time_s", hello ? json(hello->sample_period_s()) : json(nullptr)},
            {"command_min", hello ? json(hello->command_min) : json(nullptr)},
            {"command_max", hello ? json(hello->command_max) : json(nullptr)},
            {"gating", r.config.gating}};
  }

  json rigs_message() const {
    json list = json::array();
    for (const auto& r : rigs) list.push_back(rig_state(*r));
    return {{"type", "rigs"}, {"rigs", list}};
  }

  void report(Rig& r) {
    const std::string now = rig_state(r).dump();
    bool changed = false;
    {
      std::lock_guard lock(r.mutex);
      changed = now != r.reported;
      r.reported = now;
    }
    if (changed) mark_rigs_dirty();
  }

  void sleep_for(std::chrono::milliseconds d) {
    const auto until = clock_type::now() + d;
    while (!stopping && clock_type::now() < until) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }

  void rig_loop(Rig& r) {
    name_this_thread("station-" + r.config.id);
    if (o.realtime_priority > 0) {
      sched_param sp{};
      sp.sched_priority = o.realtime_priority;
      if (const int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp); e != 0)
        log("rig " + r.config.id + ": no real-time priority (" + std::strerror(e) + "); its thread runs with normal scheduling");
    }
    while (!stopping) {
      if (!r.device.configured()) {
        std::optional<Rig::Start> waiting;
        {
          std::lock_guard lock(r.mutex);
          waiting.swap(r.start);
        }
        if (waiting) refuse_start(r, waiting->run, "rig " + r.config.id + " is offline: " + r.device.state_reason());
        const std::string before = r.device.state_reason();
        if (const std::string why = r.device.configure(std::chrono::seconds(1)); why.empty()) {
          log("rig " + r.config.id + " online on " + r.config.device + " (firmware " + firmware_text(*r.device.hello()) + ")");
        } else {
          if (before != why) log("rig " + r.config.id + " offline: " + why);
          report(r);
          sleep_for(std::chrono::milliseconds(1000));
          continue;
        }
        report(r);
        continue;
      }
      std::optional<Rig::Start> start;
      {
        std::lock_guard lock(r.mutex);
        start.swap(r.start);
      }
      if (start) {
        run_session(r, *start);
        report(r);
        continue;
      }
      if (const std::string lost = r.device.watch(std::chrono::milliseconds(50)); !lost.empty()) {
        log("rig " + r.config.id + " offline: " + lost);
        report(r);
      }
    }
  }

  void spool_chunk(std::int64_t run, const control::Trace& trace, long from, long to) {
    while (from < to) {
      const long n = std::min(to - from, kChunkMax);
      TraceChunk c = trace_chunk(trace, from, n);   // a copy of the rows: a few kB
      spool({{"type", "chunk"}, {"run", run}, {"first", from}, {"count", n}, {"columns", trace.columns()}}, std::move(c.data));
      from += n;
    }
  }

  void refuse_start(Rig& r, std::int64_t run, const std::string& why) {
    log("rig " + r.config.id + ": run " + std::to_string(run) + " not started: " + why);
    spool({{"type", "ended"}, {"run", run}, {"outcome", "fault"}, {"reason", why}, {"samples", 0}, {"metrics", nullptr}});
    std::lock_guard lock(r.mutex);
    r.run = 0;
  }

  void run_session(Rig& r, const Rig::Start& start) {
    const std::int64_t run_id = start.run;
    config::ParseOptions po = sim::parse_options();
    po.max_duration_s = 4 * 3600.0;   // the server admitted it under its own limits
    std::optional<config::Experiment> parsed;
    try {
      parsed.emplace(config::parse_experiment(start.document, po));
    } catch (const std::exception& e) {
      return refuse_start(r, run_id, std::string("the station refused the experiment: ") + config::excerpt(e.what(), 600));
    }
    const auto hello = r.device.hello();
    if (!hello) return refuse_start(r, run_id, "rig " + r.config.id + " is offline: " + r.device.state_reason());
    if (parsed->plant.preset != r.config.preset)
      return refuse_start(r, run_id, "rig " + r.config.id + " is a " + r.config.preset + " rig, not " + parsed->plant.preset);
    rig::RigPlantOptions ro;
    // as the driver's default: at least 5 ms (a loaded host delays a pty's data by a few ms)
    ro.missing_sample_timeout = std::chrono::duration_cast<clock_type::duration>(
        std::chrono::duration<double>(std::max(o.sample_timeout_periods * hello->sample_period_s(), 0.005)));
    std::unique_ptr<control::Plant> plant;
    try {
      plant = r.device.activate(parsed->sample_time_s, ro);
    } catch (const std::exception& e) {
      return refuse_start(r, run_id, std::string("rig ") + r.config.id + ": " + e.what());
    }
    const rig::RigPlant* driver = r.device.active_driver();
    LiveRun live(std::move(*parsed), std::move(plant));
    auto& loop = live.loop();
    loop.reserve();
    const auto interval = std::chrono::duration_cast<clock_type::duration>(std::chrono::duration<double>(o.chunk_interval_s));
    const auto grace_us = static_cast<std::int64_t>(o.grace_s * 1e6);
    std::string outcome, reason;
    log("rig " + r.config.id + ": run " + std::to_string(run_id) + " starts (session " + start.session + ")");
    try {
      loop.start();   // the rig's sample 0
      spool({{"type", "started"}, {"run", run_id}, {"sample", 0}});
    } catch (const std::exception& e) {
      outcome = "fault";
      reason = e.what();
    }
    long sent = 0;
    auto next_chunk = clock_type::now() + interval;
    const std::int64_t started_us = now_us();
    while (outcome.empty()) {
      const long k = loop.samples_done();
      if (k >= loop.samples_total()) {
        outcome = "completed";
        break;
      }
      {
        std::lock_guard lock(r.mutex);
        if (r.stop) {
          outcome = "stopped";
          reason = *r.stop;
        }
        while (outcome.empty() && !r.changes.empty()) {
          auto [change_seq, change] = std::move(r.changes.front());
          r.changes.pop_front();
          try {
            PreparedChange p = live.prepare_change(change, k);
            json recorded = p.recorded;
            live.install_change(std::move(p));
            spool({{"type", "changed"}, {"run", run_id}, {"change_seq", change_seq}, {"sample", k}, {"change", recorded}});
          } catch (const std::exception& e) {
            spool({{"type", "change_refused"}, {"run", run_id}, {"change_seq", change_seq},
                   {"error", config::excerpt(e.what(), 900)}});
          }
        }
      }
      if (!outcome.empty()) break;
      if (behind) {
        outcome = "fault";
        reason = "the station's spool cannot keep up (its disk is full or stalled): the run ends and the rig goes safe";
        break;
      }
      if (stopping) {
        outcome = "stopped";
        reason = stop_reason;
        break;
      }
      if (up && o.server_silence_s > 0) {
        // A link that is up but silent (a half-open TCP connection): the server pings every few
        // seconds and acknowledges every chunk, so this long without a frame is a lost link.
        const std::int64_t silent = now_us() - std::max(heard_us.load(), started_us);
        if (silent > static_cast<std::int64_t>((o.server_silence_s + o.grace_s) * 1e6)) {
          char buf[220];
          std::snprintf(buf, sizeof buf,
                        "nothing was heard from the lab server for more than %g s: the station ended the run and made "
                        "the rig safe",
                        o.server_silence_s + o.grace_s);
          outcome = "stopped";
          reason = buf;
          break;
        }
      }
      if (!up) {
        const std::int64_t down = now_us() - down_since_us.load();
        if (down > grace_us) {
          char buf[200];
          std::snprintf(buf, sizeof buf,
                        "the link to the lab server was down for more than %g s: the station ended the run and made "
                        "the rig safe",
                        o.grace_s);
          outcome = "stopped";
          reason = buf;
          break;
        }
      }
      const auto now = clock_type::now();
      if (now >= next_chunk) {
        spool_chunk(run_id, loop.trace(), sent, k);
        sent = k;
        next_chunk += interval;
        if (next_chunk < now) next_chunk = now + interval;
      }
      try {
        loop.step();   // the command of sample k, then the rig's sample k + 1
      } catch (const std::exception& e) {
        outcome = "fault";
        reason = e.what();
      }
    }
    end_run(r, live, driver, run_id, sent, outcome, reason);
  }

  // The end of a run, however it came: the rig goes safe first, then the rest is spooled.
  void end_run(Rig& r, LiveRun& live, const rig::RigPlant* driver, std::int64_t run_id, long sent, const std::string& outcome,
               const std::string& reason) {
    auto& loop = live.loop();
    json extra;
    if (driver) {
      const auto lat = driver->latency_summary();
      extra = {{"rig_commands_clamped", driver->saturations()},
               {"rig_samples_received", driver->samples_received()},
               {"rig_latency_p50_s", lat.p50_s},
               {"rig_latency_p99_s", lat.p99_s}};
      std::lock_guard lock(r.mutex);
      r.latency = {{"count", lat.count}, {"p50_s", lat.p50_s}, {"p99_s", lat.p99_s}, {"max_s", lat.max_s},
                   {"mean_s", lat.mean_s}};
    }
    const std::string lost = r.device.deactivate();
    if (!lost.empty()) log("rig " + r.config.id + " offline: " + lost);
    const long samples = loop.samples_done();
    spool_chunk(run_id, loop.trace(), sent, samples);
    json metrics = nullptr;
    if (samples >= 2) metrics = config::metrics_to_json(loop.metrics(live.experiment().metrics_options));
    if (extra.is_object()) {
      if (metrics.is_null()) metrics = json::object();
      metrics.update(extra);
    }
    spool({{"type", "ended"}, {"run", run_id}, {"outcome", outcome}, {"reason", reason}, {"samples", samples},
           {"metrics", metrics}});
    log("rig " + r.config.id + ": run " + std::to_string(run_id) + " " + outcome + " at sample " + std::to_string(samples) +
        (reason.empty() ? "" : ": " + reason));
    std::lock_guard lock(r.mutex);
    r.run = 0;
    r.stop.reset();
    r.changes.clear();
  }

  Rig* find(const std::string& id) {
    for (auto& r : rigs)
      if (r->config.id == id) return r.get();
    return nullptr;
  }
  Rig* running(std::int64_t run) {
    for (auto& r : rigs) {
      std::lock_guard lock(r->mutex);
      if (r->run == run) return r.get();
    }
    return nullptr;
  }
};

StationRunner::StationRunner(std::vector<rig::RigConfig> rigs, StationRunnerOptions options)
    : impl_(std::make_unique<Impl>()) {
  auto& m = *impl_;
  m.o = std::move(options);
  m.down_since_us = Impl::now_us();
  try {
    m.open_spool();
  } catch (const std::exception& e) {
    throw std::runtime_error("the spool " + m.o.spool.string() + " cannot be opened: " + e.what());
  }
  for (auto& c : rigs) m.rigs.push_back(std::make_unique<Impl::Rig>(std::move(c)));
  m.spool_thread = std::thread([&m] { m.spool_loop(); });
  for (auto& r : m.rigs) {
    Impl::Rig* p = r.get();
    r->thread = std::thread([&m, p] { m.rig_loop(*p); });
  }
}

StationRunner::~StationRunner() { shutdown(); }

void StationRunner::shutdown(const std::string& reason) {
  auto& m = *impl_;
  if (m.stopping.load()) return;
  m.stop_reason = reason;
  if (m.stopping.exchange(true)) return;
  for (auto& r : m.rigs)
    if (r->thread.joinable()) r->thread.join();
  {
    std::lock_guard lock(m.spool_mutex);
    m.spool_stop = true;
    m.spool_cv.notify_all();
  }
  if (m.spool_thread.joinable()) m.spool_thread.join();
}

json StationRunner::rig_list() const {
  json list = json::array();
  for (const auto& r : impl_->rigs) list.push_back({{"id", r->config.id}, {"preset", r->config.preset}});
  return list;
}

json StationRunner::rigs_message() const { return impl_->rigs_message(); }

void StationRunner::link_up(Send send) {
  auto& m = *impl_;
  std::lock_guard lock(m.spool_mutex);
  m.send = std::move(send);
  m.resend = true;
  m.rigs_dirty = true;
  m.up = true;
  m.spool_cv.notify_all();
}

void StationRunner::link_down() {
  auto& m = *impl_;
  std::lock_guard lock(m.spool_mutex);
  if (m.up) m.down_since_us = Impl::now_us();
  m.up = false;
  m.send = nullptr;
  m.resend = true;
}

std::string StationRunner::on_message(const std::string& text) {
  auto& m = *impl_;
  m.heard_us = Impl::now_us();
  if (text.size() > kMaxStationMessageBytes) return "a message longer than 1 MiB";
  json j;
  try {
    j = config::parse_json_text(text);   // the depth and UTF-8 limits of the server's own parsing
  } catch (const config::JsonTextError& e) {
    return std::string("a message that is not JSON the station reads: ") + config::excerpt(e.what(), 200);
  }
  if (!j.is_object() || !j.contains("type") || !j["type"].is_string()) return "a message that is not a JSON object with a type";
  const std::string type = j["type"];
  auto id_of = [&](const char* key) -> std::int64_t {
    return j.contains(key) && j[key].is_number_integer() ? j[key].get<std::int64_t>() : 0;
  };
  if (type == "ack") {
    const auto seq = id_of("seq");
    if (seq <= 0) return "an ack without its seq";
    std::lock_guard lock(m.spool_mutex);
    m.acks.push_back(seq);
    m.spool_cv.notify_all();
    return "";
  }
  const std::int64_t run = id_of("run");
  if (run <= 0) return "a " + config::excerpt(type, 40) + " without its run";
  if (type == "start") {
    if (!j.contains("rig") || !j["rig"].is_string() || !j.contains("document") || !j["document"].is_object())
      return "a start without its rig or document";
    {
      std::lock_guard lock(m.spool_mutex);
      if (!m.runs_seen.insert(run).second) return "";   // a start repeated after a reconnect
    }
    Impl::Rig* r = m.find(j["rig"]);
    if (!r) {
      m.spool({{"type", "ended"}, {"run", run}, {"outcome", "fault"},
               {"reason", "this station has no rig " + config::excerpt(j["rig"].get<std::string>(), 64)},
               {"samples", 0}, {"metrics", nullptr}});
      return "";
    }
    if (!r->device.configured()) {
      m.spool({{"type", "ended"}, {"run", run}, {"outcome", "fault"},
               {"reason", "rig " + r->config.id + " is offline: " + r->device.state_reason()}, {"samples", 0}, {"metrics", nullptr}});
      return "";
    }
    std::lock_guard lock(r->mutex);
    if (r->run != 0) {
      m.spool({{"type", "ended"}, {"run", run}, {"outcome", "fault"},
               {"reason", "rig " + r->config.id + " is busy with run " + std::to_string(r->run)},
               {"samples", 0}, {"metrics", nullptr}});
      return "";
    }
    r->run = run;
    r->stop.reset();
    r->changes.clear();
    r->start = Impl::Rig::Start{run, j.value("session", ""), j["document"]};
    return "";
  }
  if (type == "stop") {
    if (Impl::Rig* r = m.running(run)) {
      std::lock_guard lock(r->mutex);
      if (!r->stop) r->stop = j.contains("reason") && j["reason"].is_string() ? config::excerpt(j["reason"].get<std::string>(), 400) : "stopped";
      return "";
    }
    bool known = false;
    {
      std::lock_guard lock(m.spool_mutex);
      known = m.runs_seen.count(run) > 0;
    }
    // A run this station never started (its start was lost with a link): its session at the
    // server waits for an end, which it gets. One that ran here has sent its own.
    if (!known)
      m.spool({{"type", "ended"}, {"run", run}, {"outcome", "fault"},
               {"reason", "this rig station does not run run " + std::to_string(run) + " (its start never arrived)"},
               {"samples", 0}, {"metrics", nullptr}});
    return "";
  }
  if (type == "change") {
    const auto change_seq = id_of("change_seq");
    if (change_seq <= 0 || !j.contains("change")) return "a change without its change_seq or change";
    Impl::Rig* r = m.running(run);
    if (!r) {
      m.spool({{"type", "change_refused"}, {"run", run}, {"change_seq", change_seq}, {"error", "the run is not running here"}});
      return "";
    }
    std::lock_guard lock(r->mutex);
    if (r->changes.size() >= 16) {
      m.spool({{"type", "change_refused"}, {"run", run}, {"change_seq", change_seq},
               {"error", "16 changes already wait for the rig's next sample"}});
      return "";
    }
    r->changes.emplace_back(change_seq, j["change"]);
    return "";
  }
  return "a message of type " + config::excerpt(type, 40) + " this station does not know";
}

std::int64_t StationRunner::spooled() const { return impl_->spooled.load(); }

void StationRunner::heard() { impl_->heard_us = Impl::now_us(); }

json StationRunner::rig_link(const std::string& rig) const {
  for (const auto& r : impl_->rigs) {
    if (r->config.id != rig) continue;
    const auto counters = r->device.link_counters();
    if (!counters) return nullptr;
    const auto& c = *counters;
    return {{"frames_ok", c.frames_ok},           {"crc_errors", c.crc_errors},
            {"framing_errors", c.framing_errors}, {"version_errors", c.version_errors},
            {"unknown_types", c.unknown_types},   {"bytes_discarded", c.bytes_discarded},
            {"bytes_received", c.bytes_received}, {"frames_sent", c.frames_sent}};
  }
  return nullptr;
}

json StationRunner::last_latency(const std::string& rig) const {
  for (const auto& r : impl_->rigs)
    if (r->config.id == rig) {
      std::lock_guard lock(r->mutex);
      return r->latency;
    }
  return nullptr;
}

}  // namespace maglev::server
