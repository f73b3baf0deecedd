// Real-time sessions: admission, pacing, control, streaming and storage (see session_manager.h).
#include "maglev/server/session_manager.h"
#include "maglev/server/frame_codec.h"
#include "maglev/server/wall_clock.h"
#include "maglev/control/version.h"

#include "maglev/config/json_text.h"
#include "maglev/sim/simulated_rig.h"
#include "thread_name.h"

#include <sodium.h>
#include <sys/resource.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <cstring>

namespace maglev::server {

using nlohmann::json;
using clock_type = std::chrono::steady_clock;

namespace {

// A running session's new samples go to the store this often. Half a second, so that with the
// writer's own delay a crash still loses at most the last second (the crash test shows it).
constexpr auto kFlushInterval = std::chrono::milliseconds(500);
// A write is tried this often in all before its data is given up (and its session faulted).
// Changes asked of a rig session that its thread has not applied yet.
constexpr std::size_t kMaxPendingChanges = 16;

std::string new_session_id() {
  unsigned char b[12];
  randombytes_buf(b, sizeof b);
  char hex[2 * sizeof b + 1];
  sodium_bin2hex(hex, sizeof hex, b, sizeof b);
  return std::string(hex);
}

std::string bytes_text(std::int64_t b) {
  char buf[48];
  if (b >= (std::int64_t{1} << 30)) std::snprintf(buf, sizeof buf, "%.2f GiB", static_cast<double>(b) / (1 << 30));
  else if (b >= (1 << 20)) std::snprintf(buf, sizeof buf, "%.1f MiB", static_cast<double>(b) / (1 << 20));
  else std::snprintf(buf, sizeof buf, "%lld bytes", static_cast<long long>(b));
  return buf;
}

std::string number_text(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", x);
  return buf;
}

}  // namespace

const char* to_string(SessionState state) {
  switch (state) {
    case SessionState::created: return "created";
    case SessionState::running: return "running";
    case SessionState::paused: return "paused";
    case SessionState::completed: return "completed";
    case SessionState::stopped: return "stopped";
    case SessionState::fault: return "fault";
    case SessionState::aborted: return "aborted";
  }
  return "unknown";
}

// ---------------------------------------------------------------- trace budget

TraceBudget::Lease& TraceBudget::Lease::operator=(Lease&& o) noexcept {
  if (this != &o) {
    release();
    budget_ = std::exchange(o.budget_, nullptr);
    bytes_ = o.bytes_;
  }
  return *this;
}

void TraceBudget::Lease::release() {
  if (budget_) budget_->used_ -= bytes_;
  budget_ = nullptr;
}

std::optional<TraceBudget::Lease> TraceBudget::take(std::int64_t bytes) {
  std::int64_t used = used_.load();
  do {
    if (used + bytes > limit_) return std::nullopt;
  } while (!used_.compare_exchange_weak(used, used + bytes));
  return Lease(this, bytes);
}

// ---------------------------------------------------------------- session

SessionState LabSession::state() {
  std::lock_guard lock(mutex_);
  return state_;
}

std::size_t LabSession::viewer_count() {
  std::lock_guard lock(mutex_);
  std::size_t n = 0;
  for (const auto& w : viewers_)
    if (!w.expired()) ++n;
  return n;
}

std::string LabSession::end_reason() {
  std::lock_guard lock(mutex_);
  return ended() ? reason_ : std::string();
}

json LabSession::status() {
  std::lock_guard lock(mutex_);
  const auto& loop = run_->loop();   // its constant parts only: the rig's thread may be stepping it
  const auto& doc = run_->experiment().document;
  size_t live_viewers = 0;
  for (const auto& w : viewers_)
    if (!w.expired()) ++live_viewers;
  json j = {{"id", id_},
            {"run_id", run_id_},
            {"state", to_string(state_)},
            {"preset", doc["plant"]["preset"]},
            {"controller_type", run_->current_controller().value("type", "")},
            {"rig", external_ ? rig_id_ : "sim:" + doc["plant"].value("preset", std::string())},
            {"sample_time_s", loop.sample_time_s()},
            {"samples_done", published_},
            {"samples_total", loop.samples_total()},
            {"t_s", static_cast<double>(published_) * loop.sample_time_s()},
            {"late_ticks", late_ticks_},
            {"viewers", live_viewers},
            {"columns", columns_},
            {"reference", run_->current_reference()},
            {"controller", run_->current_controller()}};
  if (ended()) j["reason"] = reason_;
  if (!ended() && stop_request_) {
    j["stopping"] = true;
    j["stop_at_sample"] = stop_at_;
  }
  return j;
}

// ---------------------------------------------------------------- manager

SessionManager::SessionManager(Store& store, const ServerOptions& options, ServerMetrics& metrics)
    : store_(store), options_(options), metrics_(metrics), budget_(options.max_live_trace_bytes),
      writer_(store, metrics, options.writer_nice) {
  init_crypto();
  const size_t n = static_cast<size_t>(std::max(1, options_.scheduler_threads));
  shards_.resize(n);
  for (size_t i = 0; i < n; ++i) shard_mutex_.push_back(std::make_unique<std::mutex>());
  for (size_t i = 0; i < n; ++i) schedulers_.emplace_back([this, i] { scheduler_loop(i); });
}

SessionManager::~SessionManager() { shutdown(); }

void SessionManager::shutdown() {
  if (stopping_.exchange(true)) return;
  for (auto& t : schedulers_) t.join();
  std::vector<std::shared_ptr<LabSession>> all;
  {
    std::lock_guard lock(sessions_mutex_);
    for (auto& [id, s] : sessions_) all.push_back(s);
  }
  for (auto& s : all) {
    std::lock_guard lock(s->mutex_);
    if (s->ended()) continue;
    // A rig's thread that still steps its session ends it itself (RigManager::shutdown runs
    // first and waits for it); one that never started it leaves it to us.
    if (s->external_ && s->runner_active_) {
      s->stop_request_ = "server shut down";
      continue;
    }
    finish(*s, SessionState::stopped, "server shut down");
  }
  writer_.stop();   // writes everything queued first
}

config::ParseOptions SessionManager::session_parse_options() const {
  config::ParseOptions popts = sim::parse_options();
  popts.max_duration_s = options_.max_session_s;
  return popts;
}

std::shared_ptr<LabSession> SessionManager::create(const User& owner, const json& document, bool start_now) {
  return create(owner, config::parse_experiment(document, session_parse_options()), start_now);
}

std::shared_ptr<LabSession> SessionManager::create(const User& owner, config::Experiment experiment, bool start_now) {
  auto plant = sim::make_simulated_rig(experiment);
  const std::string rig = "sim:" + experiment.plant.preset;
  auto s = std::shared_ptr<LabSession>(new LabSession());
  s->run_ = std::make_unique<LiveRun>(std::move(experiment), std::move(plant));   // reserves nothing
  return admit(owner, std::move(s), start_now, rig);
}

std::shared_ptr<LabSession> SessionManager::create_external(const User& owner, config::Experiment experiment,
                                                            ExternalPlant external, bool start_now) {
  auto s = std::shared_ptr<LabSession>(new LabSession());
  s->run_ = std::make_unique<LiveRun>(std::move(experiment), std::move(external.plant));
  s->external_ = true;
  s->rig_id_ = external.rig_id;
  s->rig_range_ = external.command_range;
  s->extra_metrics_ = std::move(external.extra_metrics);
  return admit(owner, std::move(s), start_now, external.rig_id);
}

std::shared_ptr<LabSession> SessionManager::admit(const User& owner, std::shared_ptr<LabSession> s, bool start_now,
                                                  const std::string& rig) {
  auto& loop = s->run_->loop();
  const auto& ex = s->run_->experiment();
  const std::int64_t samples = loop.samples_total();
  const auto columns = static_cast<std::int64_t>(loop.trace().columns());
  // What the run would take: in memory while live (a row of doubles and a saturation byte per
  // sample) and in the store (its document and the rows).
  if (samples > options_.max_samples_per_run)
    throw DomainError(ErrorKind::too_large, "the run would have " + std::to_string(samples) + " samples (duration_s " +
                                number_text(ex.duration_s) + " s / sample_time_s " + number_text(ex.sample_time_s) +
                                " s); this server runs at most " +
                                std::to_string(options_.max_samples_per_run) +
                                " per run (max_samples_per_run): shorten the run or lengthen the sample time");
  const std::int64_t trace_bytes = samples * (columns * 8 + 1);
  const std::string document_text = config::safe_dump(ex.document);
  const std::int64_t store_bytes = static_cast<std::int64_t>(document_text.size()) + samples * columns * 8;
  if (const auto backlog = writer_.backlog_bytes(); backlog > options_.store_queue_high_water_bytes)
    throw DomainError(ErrorKind::unavailable, "the storage writer is " + bytes_text(backlog) + " behind (store_queue_high_water_bytes = " +
                                bytes_text(options_.store_queue_high_water_bytes) +
                                "); new sessions wait until it catches up",
                       5);
  if (options_.max_user_storage_bytes > 0) {
    // Stored runs, plus what the user's live sessions will still write.
    std::int64_t pending = 0;
    {
      std::lock_guard lock(sessions_mutex_);
      for (auto& [id, other] : sessions_) {
        if (other->owner_id_ != owner.id) continue;
        std::lock_guard l2(other->mutex_);
        if (!other->ended()) pending += std::max<std::int64_t>(0, other->planned_store_bytes_ - other->flushed_bytes_);
      }
    }
    const std::int64_t stored = store_.stored_bytes(owner.id);
    if (stored + pending + store_bytes > options_.max_user_storage_bytes)
      throw DomainError(ErrorKind::too_large, "your runs take " + bytes_text(stored + pending) + " of your storage quota of " +
                                  bytes_text(options_.max_user_storage_bytes) + " (max_user_storage_bytes), and this run needs " +
                                  bytes_text(store_bytes) + ": delete runs you no longer need (DELETE /api/runs/{id})");
  }
  {
    std::lock_guard lock(sessions_mutex_);
    std::int64_t mine = 0, live = 0;
    for (auto& [id, other] : sessions_) {
      std::lock_guard l2(other->mutex_);
      if (other->ended()) continue;
      ++live;
      if (other->owner_id_ == owner.id) ++mine;
    }
    if (live >= options_.max_sessions_total)
      throw DomainError(ErrorKind::busy, "the server runs its limit of " + std::to_string(options_.max_sessions_total) +
                                  " sessions (max_sessions_total); try again later",
                         30);
    if (mine >= options_.max_sessions_per_user)
      throw DomainError(ErrorKind::busy, "you already have " + std::to_string(mine) + " live sessions (max_sessions_per_user = " +
                                  std::to_string(options_.max_sessions_per_user) + "); stop one first");
    auto lease = budget_.take(trace_bytes);
    if (!lease)
      throw DomainError(ErrorKind::busy, "the live sessions hold " + bytes_text(budget_.used()) + " of the server's " +
                                  bytes_text(budget_.limit()) + " of trace memory (max_live_trace_bytes) and this run needs " +
                                  bytes_text(trace_bytes) + "; try again when sessions have ended, or make the run shorter",
                         30);
    s->trace_lease_ = std::move(*lease);
    s->planned_store_bytes_ = store_bytes;
    do s->id_ = new_session_id();
    while (sessions_.count(s->id_));
    s->owner_id_ = owner.id;
    s->self_ = s;
    const auto& tr = loop.trace();
    for (const auto& c : tr.column_names()) s->columns_.push_back(c);
    for (size_t c = 0; c < s->columns_.size(); ++c)
      if (s->columns_[c] == "saturated") s->saturated_col_ = static_cast<int>(c);
    RunStart rs;
    rs.owner_id = owner.id;
    rs.document = ex.document;
    rs.preset = ex.plant.preset;
    rs.controller_type = ex.document["controller"].value("type", "");
    rs.rig = rig;
    rs.sample_time_s = ex.sample_time_s;
    rs.samples_planned = samples;
    rs.columns = s->columns_;
    rs.started_at_ms = unix_ms();
    rs.software_version = software_version();
    s->run_id_ = store_.create_run(rs);   // throws StoreError: the lease goes with s
    s->last_action_ = clock_type::now();
  }
  // Admitted: the trace is reserved (and its first pages mapped) here, on the caller's thread,
  // not in the real-time loop. A simulated session is started too (its first measurement).
  if (s->external_) loop.reserve();
  else loop.start();
  {
    std::lock_guard lock(sessions_mutex_);
    sessions_[s->id_] = s;
    ++metrics_.sessions_live;
    ++metrics_.sessions_started;
  }
  {
    const size_t shard = next_shard_++ % shards_.size();
    std::lock_guard lock(*shard_mutex_[shard]);
    shards_[shard].push_back(s);
  }
  if (start_now) start(*s);
  return s;
}

std::shared_ptr<LabSession> SessionManager::find(const std::string& id) {
  std::lock_guard lock(sessions_mutex_);
  auto it = sessions_.find(id);
  return it == sessions_.end() ? nullptr : it->second;
}

std::vector<std::shared_ptr<LabSession>> SessionManager::list(std::optional<std::int64_t> owner_id) {
  std::lock_guard lock(sessions_mutex_);
  std::vector<std::shared_ptr<LabSession>> out;
  for (auto& [id, s] : sessions_)
    if (!owner_id || s->owner_id_ == *owner_id) out.push_back(s);
  return out;
}

// ---------------------------------------------------------------- control

void SessionManager::start(LabSession& s) {
  std::lock_guard lock(s.mutex_);
  if (s.state_ != SessionState::created)
    throw DomainError(ErrorKind::conflict, std::string("session is ") + to_string(s.state_) + "; only a created session can start");
  const auto now = clock_type::now();
  s.state_ = SessionState::running;
  s.t0_ = now;
  s.viewer_seen_ = now;
  s.next_frame_ = now;
  s.next_flush_ = now + kFlushInterval;
  s.last_action_ = now;
  add_event(s, {{"event", "started"}, {"sample", 0}});
}

void SessionManager::pause(LabSession& s) {
  std::lock_guard lock(s.mutex_);
  if (s.state_ != SessionState::running)
    throw DomainError(ErrorKind::conflict, std::string("session is ") + to_string(s.state_) + "; only a running session can pause");
  if (s.external_)
    throw DomainError(ErrorKind::conflict, "a session on the physical rig " + s.rig_id_ +
                                " cannot pause (the rig cannot hold the ball without its controller): stop it instead");
  const auto now = clock_type::now();
  advance(s, now);   // every sample due before the pause is taken
  if (s.ended()) return;
  s.state_ = SessionState::paused;
  s.paused_at_ = now;
  s.last_action_ = now;
  add_event(s, {{"event", "paused"}, {"sample", s.run_->loop().samples_done()}});
  send_frame(s, now);
}

void SessionManager::resume(LabSession& s) {
  std::lock_guard lock(s.mutex_);
  if (s.state_ != SessionState::paused)
    throw DomainError(ErrorKind::conflict, std::string("session is ") + to_string(s.state_) + "; only a paused session can resume");
  const auto now = clock_type::now();
  s.t0_ += now - s.paused_at_;
  s.state_ = SessionState::running;
  s.last_action_ = now;
  add_event(s, {{"event", "resumed"}, {"sample", s.run_->loop().samples_done()}});
}

json SessionManager::stop(LabSession& s, const std::string& reason) {
  json status;
  {
    std::lock_guard lock(s.mutex_);
    if (s.ended())
      throw DomainError(ErrorKind::conflict, std::string("session has already ended (") + to_string(s.state_) + ")");
    if (s.external_ && s.runner_active_) {
      // The rig's thread is waiting for the rig's next sample: it ends the session there.
      if (!s.stop_request_) {
        s.stop_request_ = reason;
        s.stop_at_ = s.published_ + 1;
      }
      s.last_action_ = clock_type::now();
    } else {
      if (s.state_ == SessionState::running && !s.external_) advance(s, clock_type::now());
      if (!s.ended()) finish(s, SessionState::stopped, reason);
    }
  }
  status = s.status();
  if (!status.contains("stop_at_sample")) status["stop_at_sample"] = status["samples_done"];
  return status;
}

void SessionManager::record_change(LabSession& s, PreparedChange&& change, long sample) {
  json recorded = change.recorded;
  s.run_->install_change(std::move(change));
  RunChange rc{sample, unix_ms(), recorded};
  StoreWriter::Job job;
  job.kind = StoreWriter::Job::Kind::change;
  job.run_id = s.run_id_;
  job.bytes = 256;
  job.run = [run_id = s.run_id_, rc](Store& st) { st.add_change(run_id, rc); };
  writer_.enqueue(std::move(job));
  add_event(s, {{"event", "changed"}, {"sample", sample}, {"change", recorded}});
}

json SessionManager::change(LabSession& s, const json& change) {
  std::lock_guard lock(s.mutex_);
  if (s.ended())
    throw DomainError(ErrorKind::conflict, std::string("session has ended (") + to_string(s.state_) + "); nothing to change");
  const auto now = clock_type::now();
  if (s.state_ == SessionState::running && !s.external_) advance(s, now);   // the change lands at the current sample
  if (s.ended()) throw DomainError(ErrorKind::conflict, "session ended before the change");
  if (s.stop_request_) throw DomainError(ErrorKind::conflict, "the session is stopping; nothing to change");
  const long requested_at = s.published_;
  const bool queued = s.external_ && s.runner_active_;
  const long sample = queued ? requested_at + 1 : requested_at;
  if (queued && s.pending_changes_.size() >= kMaxPendingChanges)
    throw DomainError(ErrorKind::busy, "the rig has " + std::to_string(kMaxPendingChanges) + " changes waiting for its next sample", 1);
  PreparedChange prepared = s.run_->prepare_change(change, sample);   // throws ConfigError, nothing changed
  json recorded = prepared.recorded;
  if (queued) s.pending_changes_.push_back({std::move(prepared), sample});
  else record_change(s, std::move(prepared), sample);
  s.last_action_ = now;
  recorded["sample"] = sample;
  recorded["requested_at_sample"] = requested_at;
  if (queued) recorded["pending"] = true;
  return recorded;
}

json SessionManager::add_viewer(LabSession& s, std::weak_ptr<Viewer> viewer) {
  std::lock_guard lock(s.mutex_);
  s.viewers_.push_back(std::move(viewer));
  ++metrics_.viewers;
  const auto& loop = s.run_->loop();
  double lo = loop.controller().output_min(), hi = loop.controller().output_max();
  json hello = {{"type", "hello"},
                {"session", s.id_},
                {"run_id", s.run_id_},
                {"state", to_string(s.state_)},
                {"columns", s.columns_},
                {"sample_time_s", loop.sample_time_s()},
                {"samples_total", loop.samples_total()},
                {"next_sample", s.frame_from_},
                {"frame_format", "MLF1"}};
  if (s.rig_range_) {
    // What the rig applies: its own range, within the controller's limits.
    hello["rig_command_min"] = s.rig_range_->first;
    hello["rig_command_max"] = s.rig_range_->second;
    lo = std::max(lo, s.rig_range_->first);
    hi = std::min(hi, s.rig_range_->second);
  }
  hello["output_min"] = lo;
  hello["output_max"] = hi;
  return hello;
}

// ---------------------------------------------------------------- simulated sessions

void SessionManager::scheduler_loop(size_t index) {
  name_this_thread("mlab-sched-" + std::to_string(index));
  auto next = clock_type::now();
  const auto tick = std::chrono::milliseconds(1);
  std::vector<std::shared_ptr<LabSession>> local;
  while (!stopping_) {
    next += tick;
    std::this_thread::sleep_until(next);
    auto now = clock_type::now();
    if (now - next > 50 * tick) next = now;   // after a long stall, do not spin to catch up ticks
    {
      std::lock_guard lock(*shard_mutex_[index]);
      local = shards_[index];
    }
    for (auto& s : local) {
      if (s->external_) continue;   // its rig's thread watches it (step_external, idle_external)
      std::lock_guard lock(s->mutex_);
      now = clock_type::now();
      if (s->ended()) continue;
      try {
        if (!s->storage_fault_.empty()) {
          finish(*s, SessionState::fault, s->storage_fault_);
        } else if (s->state_ == SessionState::running) {
          advance(*s, now);
        } else if ((s->state_ == SessionState::created || s->state_ == SessionState::paused) &&
                   now - s->last_action_ > std::chrono::duration<double>(options_.idle_timeout_s)) {
          finish(*s, SessionState::stopped, "idle for more than " + std::to_string(options_.idle_timeout_s) + " s");
        }
      } catch (const std::exception& e) {
        // Nothing a session does may end the scheduler (every session on it would die with it).
        std::fprintf(stderr, "maglev-lab: session %s failed: %s\n", s->id_.c_str(), config::excerpt(e.what(), 300).c_str());
        if (!s->ended()) {
          try {
            finish(*s, SessionState::fault, std::string("internal error: ") + config::excerpt(e.what(), 300));
          } catch (...) {
            s->state_ = SessionState::fault;
            s->finished_ = true;
          }
        }
      }
    }
    // forget ended sessions a minute after their end (their runs stay in the store)
    std::lock_guard lock(*shard_mutex_[index]);
    auto& shard = shards_[index];
    for (size_t i = 0; i < shard.size();) {
      bool drop = false;
      if (!shard[i]->external_ || shard[i]->finished_) {
        std::lock_guard l2(shard[i]->mutex_);
        drop = shard[i]->ended() && now - shard[i]->ended_at_ > std::chrono::seconds(60);
      }
      if (drop) {
        {
          std::lock_guard l3(sessions_mutex_);
          sessions_.erase(shard[i]->id_);
        }
        shard[i] = shard.back();
        shard.pop_back();
      } else {
        ++i;
      }
    }
  }
}

void SessionManager::advance(LabSession& s, clock_type::time_point now) {
  auto& loop = s.run_->loop();
  const double Ts = loop.sample_time_s();
  const double elapsed = std::chrono::duration<double>(now - s.t0_).count();
  long due = static_cast<long>(std::floor(elapsed / Ts)) + 1;   // samples 0..due-1 are due
  if (due > loop.samples_total()) due = loop.samples_total();
  const long before = loop.samples_done();
  // A sample computed more than max(Ts, 1 ms) after its due time is a late tick. Counted per
  // sample, so a starved scheduler that catches up in few long passes reports all it missed.
  const double late_after = std::max(Ts, 1e-3);
  const long on_time_from = static_cast<long>(std::floor((elapsed - late_after) / Ts)) + 1;
  if (on_time_from > before) {
    const long late = std::min(due, on_time_from) - before;
    s.late_ticks_ += late;
    metrics_.late_ticks += late;
  }
  try {
    while (loop.samples_done() < due) {
      loop.step();
      note_events(s, loop.samples_done() - 1);
    }
  } catch (const std::exception& e) {
    // The simulated plant can fail (an accepted document whose simulation diverges: a coil
    // current far from anything the controller can hold). The session ends there as a fault,
    // with the samples before it; the scheduler and every other session go on.
    s.published_ = loop.samples_done();
    metrics_.samples += loop.samples_done() - before;
    finish(s, SessionState::fault,
           "the simulation failed at sample " + std::to_string(loop.samples_done()) + ": " + config::excerpt(e.what(), 300));
    return;
  }
  s.published_ = loop.samples_done();
  metrics_.samples += loop.samples_done() - before;
  if (loop.samples_done() >= loop.samples_total()) {
    finish(s, SessionState::completed, "");
    return;
  }
  if (now >= s.next_frame_) send_frame(s, now);
  if (now >= s.next_flush_) {
    flush(s);
    s.next_flush_ = now + kFlushInterval;
  }
}

// The events of sample k: a new contact with a travel limit, the start of a saturation.
void SessionManager::note_events(LabSession& s, long k) {
  const long contacts = s.run_->plant().events().contact_events;
  if (contacts != s.contacts_seen_) {
    s.contacts_seen_ = contacts;
    add_event(s, {{"event", "contact"}, {"sample", k}, {"contact_events", contacts}});
  }
  if (s.saturated_col_ >= 0) {
    const bool sat = s.run_->loop().trace().column(static_cast<size_t>(s.saturated_col_))[static_cast<size_t>(k)] != 0.0;
    if (sat && !s.saturated_) add_event(s, {{"event", "saturation"}, {"sample", k}});
    s.saturated_ = sat;
  }
}

void SessionManager::add_event(LabSession& s, json event) {
  const auto& loop = s.run_->loop();
  event["t_s"] = static_cast<double>(event.value("sample", 0L)) * loop.sample_time_s();
  if (s.pending_events_.size() < 1000) s.pending_events_.push_back(std::move(event));
}

void SessionManager::send_frame(LabSession& s, clock_type::time_point now) {
  const auto period = std::chrono::duration_cast<clock_type::duration>(
      std::chrono::duration<double>(1.0 / options_.frame_rate_hz));
  // On a fixed schedule (a late pass does not push the next frames back), but never more than
  // one frame behind: after a stall the next frame is one period from now.
  s.next_frame_ += period;
  if (s.next_frame_ < now) s.next_frame_ = now + period;
  if (!s.pending_events_.empty()) {
    json msg = {{"type", "events"}, {"events", s.pending_events_}};
    s.pending_events_ = json::array();
    broadcast(s, std::make_shared<const std::string>(config::safe_dump(msg)), false);
  }
  const long from = s.frame_from_, to = s.published_;
  if (to <= from) return;
  auto frame = std::make_shared<const std::string>(encode_frame(s.run_->loop().trace(), from, to));
  s.frame_from_ = to;
  broadcast(s, std::move(frame), true);
}

void SessionManager::broadcast(LabSession& s, std::shared_ptr<const std::string> message, bool binary) {
  for (size_t i = 0; i < s.viewers_.size();) {
    if (auto v = s.viewers_[i].lock()) {
      if (binary) {
        if (v->send(message, true)) ++metrics_.frames_sent;
        else ++metrics_.frames_dropped;
      } else {
        v->send(message, false);
      }
      ++i;
    } else {
      s.viewers_[i] = s.viewers_.back();
      s.viewers_.pop_back();
      --metrics_.viewers;
    }
  }
}

void SessionManager::flush(LabSession& s) {
  const long to = s.published_;
  if (to > s.flushed_to_) {
    auto chunk = std::make_shared<TraceChunk>(trace_chunk(s.run_->loop().trace(), s.flushed_to_, to - s.flushed_to_));
    const auto run_id = s.run_id_;
    const auto late = s.late_ticks_;
    StoreWriter::Job job;
    job.kind = StoreWriter::Job::Kind::chunk;
    job.run_id = run_id;
    job.bytes = chunk->data.size();
    job.first_sample = s.flushed_to_;
    // A chunk that cannot be stored ends the session at its first sample.
    job.on_lost = [session = s.self_](const std::string& error, std::int64_t first_sample) {
      if (auto live = session.lock()) storage_lost(*live, error, first_sample);
    };
    job.run = [run_id, chunk, to, late](Store& st) {
      st.append_trace_chunk(run_id, *chunk);
      st.update_progress(run_id, to, late);
    };
    s.flushed_bytes_ += static_cast<std::int64_t>(chunk->data.size());
    s.flushed_to_ = to;
    writer_.enqueue(std::move(job));
  }
}

void SessionManager::finish(LabSession& s, SessionState state, const std::string& reason) {
  const auto now = clock_type::now();
  s.state_ = state;
  s.reason_ = reason;
  s.ended_at_ = now;
  s.finished_ = true;
  s.stop_request_.reset();
  s.pending_changes_.clear();
  --metrics_.sessions_live;
  flush(s);
  const auto& loop = s.run_->loop();
  json metrics = nullptr;
  if (s.published_ >= 2) metrics = config::metrics_to_json(loop.metrics(s.run_->experiment().metrics_options));
  if (s.extra_metrics_) {
    json extra = s.extra_metrics_();
    if (metrics.is_null()) metrics = json::object();
    if (extra.is_object()) metrics.update(extra);
  }
  // A run whose trace lost a chunk says how much of it is stored: the samples before that chunk.
  const long stored = s.storage_fault_.empty() ? s.published_ : std::min(s.published_, s.storage_fault_sample_);
  RunFinish f{to_string(state), reason, metrics, stored, s.late_ticks_, unix_ms()};
  StoreWriter::Job job;
  job.kind = StoreWriter::Job::Kind::finish;
  job.run_id = s.run_id_;
  job.bytes = 1024;
  job.run = [run_id = s.run_id_, f](Store& st) { st.finish_run(run_id, f); };
  writer_.enqueue(std::move(job));
  add_event(s, {{"event", "stopped"},
                {"sample", s.published_},
                {"outcome", to_string(state)},
                {"reason", reason},
                {"metrics", metrics}});
  send_frame(s, now);
  for (auto& w : s.viewers_)
    if (auto v = w.lock()) v->finish();
  // Its rows are stored (or queued for the writer) and sent: the memory goes back at once, not
  // when the session is forgotten a minute later.
  s.run_->loop().release_trace();
  s.trace_lease_.release();
}

// ---------------------------------------------------------------- sessions on a physical rig

void SessionManager::watch_external(LabSession& s, clock_type::time_point now) {
  bool any = false;
  for (const auto& w : s.viewers_) any = any || !w.expired();
  if (any) {
    s.viewer_seen_ = now;
    return;
  }
  const double gone_s = std::chrono::duration<double>(now - s.viewer_seen_).count();
  if (gone_s > options_.rig_viewer_timeout_s) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "no viewer for %g s on the physical rig %s: stopped and the rig made safe",
                  options_.rig_viewer_timeout_s, s.rig_id_.c_str());
    finish(s, SessionState::stopped, buf);
  }
}

bool SessionManager::between_samples(LabSession& s) {
  auto& loop = s.run_->loop();
  const long k = loop.samples_done();   // the sample the loop goes on with
  const long before = s.published_;
  s.published_ = k;
  metrics_.samples += k - before;
  if (k > 0 && k > before) note_events(s, k - 1);
  const auto now = clock_type::now();
  if (k >= loop.samples_total()) {
    finish(s, SessionState::completed, "");
    return false;
  }
  if (!s.storage_fault_.empty()) {
    finish(s, SessionState::fault, s.storage_fault_);
    return false;
  }
  if (s.stop_request_) {
    const std::string reason = *s.stop_request_;
    finish(s, SessionState::stopped, reason);   // lands at sample k (the stop_at_ it was promised)
    return false;
  }
  while (!s.pending_changes_.empty()) {
    auto p = std::move(s.pending_changes_.front());
    s.pending_changes_.pop_front();
    record_change(s, std::move(p.change), k);
  }
  if (k % 50 == 0) {
    watch_external(s, now);
    if (s.ended()) return false;
  }
  if (now >= s.next_frame_) send_frame(s, now);
  if (now >= s.next_flush_) {
    flush(s);
    s.next_flush_ = now + kFlushInterval;
  }
  return true;
}

bool SessionManager::start_external(LabSession& s) {
  {
    std::lock_guard lock(s.mutex_);
    if (s.ended()) return false;
    if (s.stop_request_) {
      finish(s, SessionState::stopped, *s.stop_request_);
      return false;
    }
    s.runner_active_ = true;   // from here on only this thread touches the loop
  }
  try {
    s.run_->loop().start();   // waits for the rig's sample 0, without the lock
  } catch (const std::exception& e) {
    std::lock_guard lock(s.mutex_);
    finish(s, SessionState::fault, e.what());
    return false;
  }
  std::lock_guard lock(s.mutex_);
  return between_samples(s);
}

bool SessionManager::step_external(LabSession& s) {
  {
    std::lock_guard lock(s.mutex_);
    if (s.ended()) return false;
  }
  try {
    s.run_->loop().step();   // sends the command, waits for the rig's next sample: no lock held
  } catch (const std::exception& e) {
    std::lock_guard lock(s.mutex_);
    s.published_ = s.run_->loop().samples_done();
    if (!s.ended()) finish(s, SessionState::fault, e.what());
    return false;
  }
  std::lock_guard lock(s.mutex_);
  return between_samples(s);
}

bool SessionManager::idle_external(LabSession& s) {
  std::lock_guard lock(s.mutex_);
  if (s.ended()) return false;
  if (!s.storage_fault_.empty()) {
    finish(s, SessionState::fault, s.storage_fault_);
    return false;
  }
  if (s.state_ == SessionState::created &&
      clock_type::now() - s.last_action_ > std::chrono::duration<double>(options_.idle_timeout_s)) {
    finish(s, SessionState::stopped, "idle for more than " + std::to_string(options_.idle_timeout_s) + " s");
    return false;
  }
  return true;
}

void SessionManager::fault_external(LabSession& s, const std::string& reason) {
  std::lock_guard lock(s.mutex_);
  if (!s.ended()) finish(s, SessionState::fault, reason);
}

// ---------------------------------------------------------------- storage writer

void SessionManager::drain_store() { writer_.drain(); }

// The writer gave up a chunk of the session's trace: the session ends as a fault at the next
// step, and the run records only the samples before the chunk.
void SessionManager::storage_lost(LabSession& s, const std::string& error, std::int64_t first_sample) {
  std::lock_guard lock(s.mutex_);
  if (!s.storage_fault_.empty()) return;
  s.storage_fault_ = "storage: the trace from sample " + std::to_string(first_sample) + " could not be stored (" +
                     config::excerpt(error, 200) + "); the run ends here";
  s.storage_fault_sample_ = static_cast<long>(first_sample);
}

}  // namespace maglev::server
