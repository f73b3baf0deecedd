// One live lab session (lab_session.h).
#include "maglev/server/lab_session.h"

#include "maglev/config/json_text.h"
#include "maglev/control/version.h"
#include "maglev/server/cluster_store.h"
#include "maglev/server/frame_codec.h"
#include "maglev/server/wall_clock.h"

#include <cmath>
#include <cstdio>
#include <cstring>

namespace maglev::server {

using nlohmann::json;
using clock_type = std::chrono::steady_clock;

namespace {

// A running session's new samples go to the store this often. Half a second, so that with the
// writer's own delay a crash still loses at most the last second (the crash test shows it).
constexpr auto kFlushInterval = std::chrono::milliseconds(500);
// Changes sent to a rig station that it has not answered yet.
constexpr std::size_t kMaxPendingChanges = 16;
// A rig's station that has sent no sample this long after the start is asked to stop.
constexpr std::chrono::seconds kRemoteStartWithin{15};
// An ended session is forgotten this long after its end.
constexpr auto kForgetAfter = std::chrono::seconds(60);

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

LabSession::LabSession(SessionContext context, config::Experiment experiment, std::unique_ptr<SampleSource> source)
    : ctx_(context),
      source_(std::move(source)),
      remote_(source_->pacing() == SampleSource::Pacing::remote),
      rig_id_(source_->rig_id()),
      rig_range_(source_->command_range()) {
  run_ = std::make_unique<LiveRun>(std::move(experiment), source_->take_plant());   // reserves nothing
  for (const auto& c : run_->loop().trace().column_names()) columns_.push_back(c);
  for (size_t c = 0; c < columns_.size(); ++c)
    if (columns_[c] == "saturated") saturated_col_ = static_cast<int>(c);
}

// ---------------------------------------------------------------- what it is

SessionState LabSession::state() {
  std::lock_guard lock(mutex_);
  return state_;
}

bool LabSession::live() {
  std::lock_guard lock(mutex_);
  return !ended();
}

std::int64_t LabSession::pending_store_bytes() {
  std::lock_guard lock(mutex_);
  return ended() ? 0 : std::max<std::int64_t>(0, planned_store_bytes_ - flushed_bytes_);
}

std::size_t LabSession::viewer_count() {
  std::lock_guard lock(mutex_);
  return viewer_count_locked();
}

std::size_t LabSession::viewer_count_locked() const {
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
  const auto& loop = run_->loop();   // its constant parts only: the source's thread may be stepping it
  const auto& doc = run_->experiment().document;
  json j = {{"id", id_},
            {"run_id", run_id_},
            {"state", to_string(state_)},
            {"preset", doc["plant"]["preset"]},
            {"controller_type", run_->current_controller().value("type", "")},
            {"rig", rig_id_},
            {"sample_time_s", loop.sample_time_s()},
            {"samples_done", published_},
            {"samples_total", loop.samples_total()},
            {"t_s", static_cast<double>(published_) * loop.sample_time_s()},
            {"late_ticks", late_ticks_},
            {"viewers", viewer_count_locked()},
            {"columns", columns_},
            {"reference", run_->current_reference()},
            {"controller", run_->current_controller()}};
  if (ended()) j["reason"] = reason_;
  if (!ended() && stop_request_) {
    j["stopping"] = true;
  }
  return j;
}

// ---------------------------------------------------------------- admission

RunCost LabSession::cost() const {
  const auto& loop = run_->loop();
  const auto& ex = run_->experiment();
  const auto document_bytes = static_cast<std::int64_t>(config::safe_dump(ex.document).size());
  return run_cost(loop.samples_total(), static_cast<std::int64_t>(columns_.size()), document_bytes, ex.duration_s,
                  ex.sample_time_s);
}

RunStart LabSession::run_start(std::int64_t owner_id) const {
  const auto& ex = run_->experiment();
  RunStart rs;
  rs.owner_id = owner_id;
  rs.document = ex.document;
  rs.preset = ex.plant.preset;
  rs.controller_type = ex.document["controller"].value("type", "");
  rs.rig = rig_id_;
  rs.sample_time_s = ex.sample_time_s;
  rs.samples_planned = run_->loop().samples_total();
  rs.columns = columns_;
  rs.started_at_ms = unix_ms();
  rs.software_version = software_version();
  return rs;
}

void LabSession::admit(std::string id, std::int64_t owner_id, std::int64_t run_id, TraceBudget::Lease lease,
                       std::int64_t planned_store_bytes) {
  id_ = std::move(id);
  owner_id_ = owner_id;
  run_id_ = run_id;
  planned_store_bytes_ = planned_store_bytes;
  std::lock_guard lock(mutex_);
  trace_lease_ = std::move(lease);
  last_action_ = clock_type::now();
}

void LabSession::prepare() {
  std::lock_guard lock(mutex_);
  // The trace is reserved (and its first pages mapped) here, on the caller's thread. A
  // wall-clock session is started too (its first measurement); a remote one records the rows
  // its station uploads.
  if (remote_) run_->loop().reserve();
  else run_->loop().start();
}

// ---------------------------------------------------------------- control

void LabSession::start() {
  std::lock_guard lock(mutex_);
  if (state_ != SessionState::created)
    throw DomainError(ErrorKind::conflict,
                      std::string("session is ") + to_string(state_) + "; only a created session can start");
  const auto now = clock_type::now();
  state_ = SessionState::running;
  t0_ = now;
  viewer_seen_ = now;
  next_frame_ = now;
  next_flush_ = now + kFlushInterval;
  last_action_ = now;
  add_event({{"event", "started"}, {"sample", 0}});
  if (remote_) {
    remote_started_ = source_->remote_start(run_id_, id_, run_->experiment().document, run_->loop().samples_total(),
                                            static_cast<std::int64_t>(columns_.size()), weak_from_this());
    if (!remote_started_) finish(SessionState::fault, "the rig's station is not connected: the run did not start");
  }
}

void LabSession::pause() {
  std::lock_guard lock(mutex_);
  if (state_ != SessionState::running)
    throw DomainError(ErrorKind::conflict,
                      std::string("session is ") + to_string(state_) + "; only a running session can pause");
  if (const std::string why = source_->pause_refusal(); !why.empty()) throw DomainError(ErrorKind::conflict, why);
  const auto now = clock_type::now();
  advance(now);   // every sample due before the pause is taken
  if (ended()) return;
  state_ = SessionState::paused;
  paused_at_ = now;
  last_action_ = now;
  add_event({{"event", "paused"}, {"sample", run_->loop().samples_done()}});
  send_frame(now);
}

void LabSession::resume() {
  std::lock_guard lock(mutex_);
  if (state_ != SessionState::paused)
    throw DomainError(ErrorKind::conflict,
                      std::string("session is ") + to_string(state_) + "; only a paused session can resume");
  const auto now = clock_type::now();
  t0_ += now - paused_at_;
  state_ = SessionState::running;
  last_action_ = now;
  add_event({{"event", "resumed"}, {"sample", run_->loop().samples_done()}});
}

json LabSession::stop(const std::string& reason) {
  {
    std::lock_guard lock(mutex_);
    if (ended())
      throw DomainError(ErrorKind::conflict, std::string("session has already ended (") + to_string(state_) + ")");
    if (remote_ && remote_started_) {
      // The station ends it at a sample it chooses and reports (remote_ended).
      if (!stop_request_) {
        stop_request_ = reason;
        source_->remote_stop(run_id_, reason);
      }
      last_action_ = clock_type::now();
    } else {
      if (state_ == SessionState::running && !remote_) advance(clock_type::now());
      if (!ended()) finish(SessionState::stopped, reason);
    }
  }
  json status = this->status();
  if (remote_ && status.value("stopping", false)) status["pending"] = true;
  else if (!status.contains("stop_at_sample")) status["stop_at_sample"] = status["samples_done"];
  return status;
}

void LabSession::shut_down() {
  std::lock_guard lock(mutex_);
  if (ended()) return;
  if (remote_ && remote_started_) {
    // The station ends its run (and uploads it); here the session is over.
    source_->remote_stop(run_id_, "the lab server shut down");
    finish(SessionState::stopped, "server shut down");
    return;
  }
  finish(SessionState::stopped, "server shut down");
}

void LabSession::record_change(PreparedChange&& change, long sample) {
  json recorded = change.recorded;
  run_->install_change(std::move(change));
  if (remote_) return;   // not started on its station: changes wait for the start
  RunChange rc{sample, unix_ms(), recorded};
  StoreWriter::Job job;
  job.kind = StoreWriter::Job::Kind::change;
  job.run_id = run_id_;
  job.bytes = 256;
  job.run = [run_id = run_id_, rc](Store& st) { st.add_change(run_id, rc); };
  ctx_.writer.enqueue(std::move(job));
  add_event({{"event", "changed"}, {"sample", sample}, {"change", recorded}});
}

json LabSession::change(const json& change) {
  std::lock_guard lock(mutex_);
  if (ended())
    throw DomainError(ErrorKind::conflict,
                      std::string("session has ended (") + to_string(state_) + "); nothing to change");
  const auto now = clock_type::now();
  if (state_ == SessionState::running && !remote_) advance(now);   // the change lands at the current sample
  if (ended()) throw DomainError(ErrorKind::conflict, "session ended before the change");
  if (stop_request_) throw DomainError(ErrorKind::conflict, "the session is stopping; nothing to change");
  if (remote_) {
    if (!remote_started_)
      throw DomainError(ErrorKind::conflict, "a session on a rig station's rig changes only while it runs: start it first");
    if (remote_changes_waiting_ >= kMaxPendingChanges)
      throw DomainError(ErrorKind::busy,
                        "the station has " + std::to_string(kMaxPendingChanges) + " changes not answered yet", 1);
    // Checked here (a bad change is refused at once, naming the field); the station checks it
    // again and applies it at the sample it reaches (remote_changed).
    PreparedChange prepared = run_->prepare_change(change, published_ + 1);
    json recorded = prepared.recorded;
    ++remote_changes_waiting_;
    source_->remote_change(run_id_, ++change_seq_, change);
    last_action_ = now;
    recorded["requested_at_sample"] = published_;
    recorded["change_seq"] = change_seq_;
    recorded["pending"] = true;
    return recorded;
  }
  const long requested_at = published_;
  const long sample = requested_at;
  PreparedChange prepared = run_->prepare_change(change, sample);   // throws ConfigError, nothing changed
  json recorded = prepared.recorded;
  record_change(std::move(prepared), sample);
  last_action_ = now;
  recorded["sample"] = sample;
  recorded["requested_at_sample"] = requested_at;
  return recorded;
}

json LabSession::add_viewer(std::weak_ptr<Viewer> viewer) {
  std::lock_guard lock(mutex_);
  viewers_.push_back(std::move(viewer));
  ++ctx_.metrics.viewers;
  const auto& loop = run_->loop();
  double lo = loop.controller().output_min(), hi = loop.controller().output_max();
  json hello = {{"type", "hello"},
                {"session", id_},
                {"run_id", run_id_},
                {"state", to_string(state_)},
                {"columns", columns_},
                {"sample_time_s", loop.sample_time_s()},
                {"samples_total", loop.samples_total()},
                {"next_sample", frame_from_},
                {"frame_format", "MLF1"}};
  if (rig_range_) {
    // What the rig applies: its own range, within the controller's limits.
    hello["rig_command_min"] = rig_range_->first;
    hello["rig_command_max"] = rig_range_->second;
    lo = std::max(lo, rig_range_->first);
    hi = std::min(hi, rig_range_->second);
  }
  hello["output_min"] = lo;
  hello["output_max"] = hi;
  return hello;
}

// ---------------------------------------------------------------- the scheduler

void LabSession::tick(time_point) {
  std::lock_guard lock(mutex_);
  const auto now = clock_type::now();   // once the lock is held
  if (ended()) return;
  const auto& options = ctx_.options;
  try {
    if (remote_ && state_ == SessionState::running) {
      // The station's rows arrive by its link: they go to the viewers at the frame rate, and a
      // session nobody watches is stopped (at the station's next sample).
      if (now >= next_frame_) send_frame(now);
      watch_viewers(now);
      // A station that never starts the run (its start was lost, the rig hangs): asked to stop
      // after kRemoteStartWithin, and ended here (stored as a fault) after twice that.
      if (!ended() && published_ == 0) {
        const auto waited = now - t0_;
        if (waited > 2 * kRemoteStartWithin) {
          remote_started_ = false;   // nothing of it reached the store: the session stores its end
          finish(SessionState::fault, "the rig's station did not start the run within " +
                                          std::to_string(2 * kRemoteStartWithin.count()) + " s");
        } else if (waited > kRemoteStartWithin && !stop_request_) {
          stop_request_ = "the rig's station did not start the run within " + std::to_string(kRemoteStartWithin.count()) + " s";
          source_->remote_stop(run_id_, *stop_request_);
        }
      }
    } else if (!storage_fault_.empty()) {
      finish(SessionState::fault, storage_fault_);
    } else if (state_ == SessionState::running) {
      advance(now);
    } else if ((state_ == SessionState::created || state_ == SessionState::paused) &&
               now - last_action_ > std::chrono::duration<double>(options.idle_timeout_s)) {
      finish(SessionState::stopped, "idle for more than " + std::to_string(options.idle_timeout_s) + " s");
    }
  } catch (const std::exception& e) {
    // Nothing a session does may end the scheduler (every session on it would die with it).
    std::fprintf(stderr, "maglev-lab: session %s failed: %s\n", id_.c_str(), config::excerpt(e.what(), 300).c_str());
    if (!ended()) {
      try {
        finish(SessionState::fault, std::string("internal error: ") + config::excerpt(e.what(), 300));
      } catch (...) {
        state_ = SessionState::fault;
      }
    }
  }
}

bool LabSession::forgettable(time_point now) {
  std::lock_guard lock(mutex_);
  return ended() && now - ended_at_ > kForgetAfter;
}

void LabSession::advance(time_point now) {
  auto& loop = run_->loop();
  const double Ts = loop.sample_time_s();
  const double elapsed = std::chrono::duration<double>(now - t0_).count();
  long due = static_cast<long>(std::floor(elapsed / Ts)) + 1;   // samples 0..due-1 are due
  if (due > loop.samples_total()) due = loop.samples_total();
  const long before = loop.samples_done();
  // A sample computed more than max(Ts, 1 ms) after its due time is a late tick. Counted per
  // sample, so a starved scheduler that catches up in few long passes reports all it missed.
  const double late_after = std::max(Ts, 1e-3);
  const long on_time_from = static_cast<long>(std::floor((elapsed - late_after) / Ts)) + 1;
  if (on_time_from > before) {
    const long late = std::min(due, on_time_from) - before;
    late_ticks_ += late;
    ctx_.metrics.late_ticks += late;
  }
  try {
    while (loop.samples_done() < due) {
      loop.step();
      note_events(loop.samples_done() - 1);
    }
  } catch (const std::exception& e) {
    // The simulated plant can fail (an accepted document whose simulation diverges: a coil
    // current far from anything the controller can hold). The session ends there as a fault,
    // with the samples before it; the scheduler and every other session go on.
    published_ = loop.samples_done();
    ctx_.metrics.samples += loop.samples_done() - before;
    finish(SessionState::fault, "the simulation failed at sample " + std::to_string(loop.samples_done()) + ": " +
                                    config::excerpt(e.what(), 300));
    return;
  }
  published_ = loop.samples_done();
  ctx_.metrics.samples += loop.samples_done() - before;
  if (loop.samples_done() >= loop.samples_total()) {
    finish(SessionState::completed, "");
    return;
  }
  if (now >= next_frame_) send_frame(now);
  if (now >= next_flush_) {
    flush();
    next_flush_ = now + kFlushInterval;
  }
}

// ---------------------------------------------------------------- events, frames, storage

// The events of sample k: a new contact with a travel limit, the start of a saturation.
void LabSession::note_events(long k) {
  const long contacts = run_->plant().events().contact_events;
  if (contacts != contacts_seen_) {
    contacts_seen_ = contacts;
    add_event({{"event", "contact"}, {"sample", k}, {"contact_events", contacts}});
  }
  if (saturated_col_ >= 0) {
    const bool sat = run_->loop().trace().column(static_cast<size_t>(saturated_col_))[static_cast<size_t>(k)] != 0.0;
    if (sat && !saturated_) add_event({{"event", "saturation"}, {"sample", k}});
    saturated_ = sat;
  }
}

void LabSession::add_event(json event) {
  event["t_s"] = static_cast<double>(event.value("sample", 0L)) * run_->loop().sample_time_s();
  if (pending_events_.size() < 1000) pending_events_.push_back(std::move(event));
}

void LabSession::send_frame(time_point now) {
  const auto period = std::chrono::duration_cast<clock_type::duration>(
      std::chrono::duration<double>(1.0 / ctx_.options.frame_rate_hz));
  // On a fixed schedule (a late pass does not push the next frames back), but never more than
  // one frame behind: after a stall the next frame is one period from now.
  next_frame_ += period;
  if (next_frame_ < now) next_frame_ = now + period;
  if (!pending_events_.empty()) {
    json msg = {{"type", "events"}, {"events", pending_events_}};
    pending_events_ = json::array();
    broadcast(std::make_shared<const std::string>(config::safe_dump(msg)), false);
  }
  const long from = frame_from_, to = published_;
  if (to <= from) return;
  auto frame = std::make_shared<const std::string>(encode_frame(run_->loop().trace(), from, to));
  frame_from_ = to;
  broadcast(std::move(frame), true);
}

void LabSession::broadcast(std::shared_ptr<const std::string> message, bool binary) {
  for (size_t i = 0; i < viewers_.size();) {
    if (auto v = viewers_[i].lock()) {
      if (binary) {
        if (v->send(message, true)) ++ctx_.metrics.frames_sent;
        else ++ctx_.metrics.frames_dropped;
      } else {
        v->send(message, false);
      }
      ++i;
    } else {
      viewers_[i] = viewers_.back();
      viewers_.pop_back();
      --ctx_.metrics.viewers;
    }
  }
}

void LabSession::flush() {
  if (remote_) return;   // the station's upload stores the run (StationHub)
  const long to = published_;
  if (to <= flushed_to_) return;
  auto chunk = std::make_shared<TraceChunk>(trace_chunk(run_->loop().trace(), flushed_to_, to - flushed_to_));
  StoreWriter::Job job;
  job.kind = StoreWriter::Job::Kind::chunk;
  job.run_id = run_id_;
  job.bytes = chunk->data.size();
  job.first_sample = flushed_to_;
  // A chunk that cannot be stored ends the session at its first sample.
  job.on_lost = [session = weak_from_this()](const std::string& error, std::int64_t first_sample) {
    if (auto live = session.lock()) live->storage_lost(error, first_sample);
  };
  job.run = [run_id = run_id_, chunk, to, late = late_ticks_](Store& st) {
    st.append_trace_chunk(run_id, *chunk);
    st.update_progress(run_id, to, late);
  };
  flushed_bytes_ += static_cast<std::int64_t>(chunk->data.size());
  flushed_to_ = to;
  ctx_.writer.enqueue(std::move(job));
}

void LabSession::finish(SessionState state, const std::string& reason) {
  const auto now = clock_type::now();
  state_ = state;
  reason_ = reason;
  ended_at_ = now;
  stop_request_.reset();
  --ctx_.metrics.sessions_live;
  flush();
  const auto& loop = run_->loop();
  json metrics = nullptr;
  if (published_ >= 2) metrics = config::metrics_to_json(loop.metrics(run_->experiment().metrics_options));
  if (remote_ && remote_metrics_.is_object()) metrics = remote_metrics_;   // the station's, with its rig's counters
  if (json extra = source_->extra_metrics(); extra.is_object()) {
    if (metrics.is_null()) metrics = json::object();
    metrics.update(extra);
  }
  // A run whose trace lost a chunk says how much of it is stored: the samples before that chunk.
  const long stored = storage_fault_.empty() ? published_ : std::min(published_, storage_fault_sample_);
  RunFinish f{to_string(state), reason, metrics, stored, late_ticks_, unix_ms()};
  json stopped = {{"event", "stopped"}, {"sample", published_}, {"outcome", to_string(state)}, {"reason", reason}, {"metrics", metrics}};
  send_frame(now);   // the last samples go out now; the stopped event once the end is stored
  if (!remote_ || !remote_started_) {   // else the station's upload stores its end
    // The viewers learn of the end only once it is stored: a page that fetches the run on
    // `stopped` finds its outcome and metrics, never "running". Stored or given up, the event
    // goes out (the writer calls one of the two, once).
    auto publish = [session = weak_from_this(), stopped] {
      if (auto live = session.lock()) live->publish_end(stopped);
    };
    StoreWriter::Job job;
    job.kind = StoreWriter::Job::Kind::finish;
    job.run_id = run_id_;
    job.bytes = 1024;
    job.run = [run_id = run_id_, f](Store& st) { st.finish_run(run_id, f); };
    job.on_stored = publish;
    job.on_failed = publish;
    ctx_.writer.enqueue(std::move(job));
  } else if (remote_end_pending_) {
    pending_stopped_ = stopped;   // sent once the station's end is stored (remote_end_stored)
  } else {
    publish_end_locked(stopped);   // a lost link: nothing of the end can be stored until it is back
  }
  {
    // It no longer counts against its owner's live sessions on the lab's servers.
    StoreWriter::Job job;
    job.bytes = 128;
    job.run = [id = id_, at = unix_ms()](Store& st) { st.cluster().end_live_session(id, at); };
    ctx_.writer.enqueue(std::move(job));
  }
  // Its rows are stored (or queued for the writer) and sent: the memory goes back at once, not
  // when the session is forgotten a minute later.
  run_->loop().release_trace();
  trace_lease_.release();
}

void LabSession::publish_end(const json& stopped) {
  std::lock_guard lock(mutex_);
  publish_end_locked(stopped);
}

void LabSession::publish_end_locked(const json& stopped) {
  if (end_published_) return;
  end_published_ = true;
  add_event(stopped);
  if (!pending_events_.empty()) {
    json msg = {{"type", "events"}, {"events", pending_events_}};
    pending_events_ = json::array();
    broadcast(std::make_shared<const std::string>(config::safe_dump(msg)), false);
  }
  for (auto& w : viewers_)
    if (auto v = w.lock()) v->finish();
}

// The writer gave up a chunk of the trace: the session ends as a fault at its next step, and the
// run records only the samples before the chunk.
void LabSession::storage_lost(const std::string& error, std::int64_t first_sample) {
  std::lock_guard lock(mutex_);
  if (!storage_fault_.empty()) return;
  storage_fault_ = "storage: the trace from sample " + std::to_string(first_sample) + " could not be stored (" +
                   config::excerpt(error, 200) + "); the run ends here";
  storage_fault_sample_ = static_cast<long>(first_sample);
}

// ---------------------------------------------------------------- a rig's session: nobody watching

void LabSession::watch_viewers(time_point now) {
  bool any = false;
  for (const auto& w : viewers_) any = any || !w.expired();
  if (any) {
    viewer_seen_ = now;
    return;
  }
  const double limit_s = ctx_.options.rig_viewer_timeout_s;
  const double gone_s = std::chrono::duration<double>(now - viewer_seen_).count();
  if (gone_s > limit_s) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "no viewer for %g s on the physical rig %s: stopped and the rig made safe", limit_s,
                  rig_id_.c_str());
    if (remote_) {
      if (!stop_request_) {
        stop_request_ = buf;
        source_->remote_stop(run_id_, buf);
      }
      return;
    }
    finish(SessionState::stopped, buf);
  }
}

}  // namespace maglev::server

namespace maglev::server {

// ---------------------------------------------------------------- a remote session

void LabSession::remote_rows(std::int64_t first, std::int64_t count, std::int64_t columns, const unsigned char* data) {
  std::lock_guard lock(mutex_);
  if (ended() || !remote_started_ || static_cast<std::size_t>(columns) != columns_.size()) return;
  auto& loop = run_->loop();
  std::vector<double> row(static_cast<std::size_t>(columns));
  const long before = published_;
  for (std::int64_t i = 0; i < count; ++i) {
    const std::int64_t k = first + i;
    if (k < published_) continue;   // already recorded (a repeated upload)
    if (k > published_) break;      // a gap: never sent by a station that sends in order
    std::memcpy(row.data(), data + static_cast<std::size_t>(i * columns) * sizeof(double), row.size() * sizeof(double));
    if (!loop.record(row)) break;
    published_ = loop.samples_done();
    note_events(k);
  }
  ctx_.metrics.samples += published_ - before;
}

void LabSession::remote_changed(std::int64_t sample, const json& recorded, std::int64_t) {
  std::lock_guard lock(mutex_);
  if (remote_changes_waiting_ > 0) --remote_changes_waiting_;
  if (ended()) return;
  run_->note_applied(recorded);
  add_event({{"event", "changed"}, {"sample", sample}, {"change", recorded}});
}

void LabSession::remote_change_refused(std::int64_t change_seq, const std::string& error) {
  std::lock_guard lock(mutex_);
  if (remote_changes_waiting_ > 0) --remote_changes_waiting_;
  if (ended()) return;
  add_event({{"event", "change_refused"}, {"sample", published_}, {"change_seq", change_seq}, {"error", error}});
}

void LabSession::remote_ended(const std::string& outcome, const std::string& reason, const json& metrics) {
  std::lock_guard lock(mutex_);
  if (ended()) return;
  remote_metrics_ = metrics;
  remote_end_pending_ = true;
  const SessionState st = outcome == "completed" ? SessionState::completed
                          : outcome == "stopped" ? SessionState::stopped
                                                 : SessionState::fault;
  finish(st, reason);
}

void LabSession::remote_end_stored() {
  std::lock_guard lock(mutex_);
  if (!pending_stopped_.is_null()) publish_end_locked(pending_stopped_);
}

void LabSession::remote_lost(const std::string& reason) {
  std::lock_guard lock(mutex_);
  // An end the station reported is published once stored (StationHub::ack_after holds this
  // session for it), a lost link or not.
  if (!ended()) finish(SessionState::fault, reason);
}

}  // namespace maglev::server
