// Real-time lab sessions: each runs the core's Loop on a simulated rig paced by the wall clock
// (or on a physical rig paced by the rig), streams its samples to WebSocket viewers and writes
// its run to the Store.
//
// Pacing. Scheduler threads (options.scheduler_threads) wake every millisecond; at each pass a
// running session computes every sample whose time has come (sample k is due at
// t0 + k·Ts of running time), so a late pass catches up without skipping a sample and a sample
// time under 1 ms is computed in bursts of at most one millisecond. A sample computed more than
// max(Ts, 1 ms) after its due time counts one late tick (per run and in /metrics).
//
// Control. Start, stop and live changes go through one interface (start, stop, change) that
// answers at once and says at which sample the action takes effect. A simulated session's
// scheduler holds the session's lock only while it computes, so an action there lands at the
// sample the session has reached. A session on a physical rig is stepped by the rig's thread,
// which waits for each of the rig's samples without the lock: an action is queued and the rig's
// thread applies it at the next sample boundary, k + 1 where k is the last sample the session
// had published when the action was asked for (docs/server.md, "Sessions on a physical rig").
//
// Streaming. At the frame rate (default 50/s) every sample since the last frame goes, as one
// binary frame, to every viewer (docs/streaming.md); events go as JSON text messages just before
// the frame that holds their sample. A viewer's send queue is bounded: when it is full the frame
// is dropped for that viewer only and counted; the session never waits for a viewer.
//
// Storage. Samples are flushed to the Store every half second through one writer thread
// (never a network thread), which commits everything queued in one transaction
// (Store::write_batch), so a crash loses at most the last second of a run. A write that fails
// is tried again (three times in all); a trace chunk that still cannot be stored ends its
// session as a fault with the reason, rather than leaving a hole in the trace. The writer's
// backlog has a high-water mark (store_queue_high_water_bytes): above it new sessions are
// refused (503); a live session's writes never are.
//
// Resources. Admission checks the samples of the run (max_samples_per_run), the user's stored
// bytes (max_user_storage_bytes) and the trace memory of all live sessions
// (max_live_trace_bytes) before anything is reserved; the trace is reserved right after
// admission, on the caller's thread, and its budget is given back when the session is dropped.
#pragma once

#include "maglev/server/live_run.h"
#include "maglev/server/domain_error.h"
#include "maglev/server/options.h"
#include "maglev/server/server_metrics.h"
#include "maglev/server/store.h"
#include "maglev/server/store_writer.h"

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace maglev::server {

// Something that receives a session's messages (a WebSocket session). send() is called with the
// session's lock held, from a scheduler thread: it must not block (queue and return).
class Viewer {
 public:
  virtual ~Viewer() = default;
  // binary: a sample frame; else a JSON text message. Returns false when it was dropped.
  virtual bool send(std::shared_ptr<const std::string> message, bool binary) = 0;
  // The session ended: the viewer may close after its queue drains.
  virtual void finish() = 0;
};

enum class SessionState { created, running, paused, completed, stopped, fault, aborted };
const char* to_string(SessionState state);


// Trace memory reserved against max_live_trace_bytes, given back when the lease goes.
class TraceBudget {
 public:
  explicit TraceBudget(std::int64_t limit_bytes) : limit_(limit_bytes) {}
  class Lease {
   public:
    Lease() = default;
    Lease(TraceBudget* budget, std::int64_t bytes) : budget_(budget), bytes_(bytes) {}
    Lease(Lease&& o) noexcept : budget_(std::exchange(o.budget_, nullptr)), bytes_(o.bytes_) {}
    Lease& operator=(Lease&& o) noexcept;
    ~Lease() { release(); }
    void release();
    std::int64_t bytes() const { return budget_ ? bytes_ : 0; }

   private:
    TraceBudget* budget_ = nullptr;
    std::int64_t bytes_ = 0;
  };
  // A lease of `bytes`, or nullopt when it would pass the limit.
  std::optional<Lease> take(std::int64_t bytes);
  std::int64_t used() const { return used_.load(); }
  std::int64_t limit() const { return limit_; }

 private:
  std::int64_t limit_;
  std::atomic<std::int64_t> used_{0};
};

class LabSession {
 public:
  const std::string& id() const { return id_; }
  std::int64_t owner_id() const { return owner_id_; }
  std::int64_t run_id() const { return run_id_; }
  // {id, run_id, state, preset, controller_type, samples_done, samples_total, t_s, late_ticks,
  //  viewers, reference, controller, outcome/reason when ended; stopping/stop_at_sample while a
  //  stop waits for the rig's next sample}
  nlohmann::json status();
  SessionState state();
  std::string end_reason();   // "" until the session has ended
  bool on_physical_rig() const { return external_; }
  std::size_t viewer_count();   // viewers connected now

 private:
  friend class SessionManager;
  std::string id_;
  std::int64_t owner_id_ = 0;
  std::int64_t run_id_ = 0;
  std::weak_ptr<LabSession> self_;
  std::mutex mutex_;
  std::unique_ptr<LiveRun> run_;
  TraceBudget::Lease trace_lease_;
  std::int64_t planned_store_bytes_ = 0;   // the run's document and full trace
  std::int64_t flushed_bytes_ = 0;         // trace bytes handed to the writer so far
  SessionState state_ = SessionState::created;
  std::string reason_;
  std::chrono::steady_clock::time_point t0_{};            // running-time origin (pauses shift it)
  std::chrono::steady_clock::time_point paused_at_{};
  std::chrono::steady_clock::time_point last_action_{};
  std::chrono::steady_clock::time_point next_frame_{};
  std::chrono::steady_clock::time_point next_flush_{};
  std::chrono::steady_clock::time_point ended_at_{};
  long published_ = 0;        // samples done, as the session's status and actions see them
  long frame_from_ = 0;       // first sample not yet sent in a frame
  long flushed_to_ = 0;       // first sample not yet written to the store
  std::int64_t late_ticks_ = 0;
  long contacts_seen_ = 0;
  bool saturated_ = false;
  int saturated_col_ = -1;
  nlohmann::json pending_events_ = nlohmann::json::array();
  std::vector<std::weak_ptr<Viewer>> viewers_;
  std::vector<std::string> columns_;
  std::string storage_fault_;   // set by the writer: the run's trace could not be stored
  long storage_fault_sample_ = 0;   // from this sample on
  // A session on a physical rig: its plant is paced by the rig's samples, so the scheduler does
  // not step it; the rig's own thread does (SessionManager::start_external/step_external), and
  // holds the session's lock only between two of the rig's samples, never while it waits for
  // one. From start_external on (runner_active_) only that thread touches the loop and ends the
  // session: stop() and change() queue their action for it (stop_request_, pending_changes_).
  // The scheduler never takes an external session's lock: it reads finished_ instead.
  bool external_ = false;
  bool runner_active_ = false;
  std::optional<std::string> stop_request_;
  long stop_at_ = 0;
  struct PendingChange {
    PreparedChange change;
    long sample = 0;   // where it lands
  };
  std::deque<PendingChange> pending_changes_;
  std::atomic<bool> finished_{false};
  std::string rig_id_;
  std::optional<std::pair<double, double>> rig_range_;    // the rig's own command range
  std::chrono::steady_clock::time_point viewer_seen_{};   // last time the session had a viewer
  std::function<nlohmann::json()> extra_metrics_;         // merged into the run's metrics at the end
  bool ended() const {
    return state_ != SessionState::created && state_ != SessionState::running && state_ != SessionState::paused;
  }
};

class SessionManager {
 public:
  SessionManager(Store& store, const ServerOptions& options, ServerMetrics& metrics);
  ~SessionManager();   // stops every live session (outcome stopped, "server shut down")
  SessionManager(const SessionManager&) = delete;
  SessionManager& operator=(const SessionManager&) = delete;

  // A session of a parsed experiment on its simulated rig: checks the limits (throws
  // DomainError: too_large past max_samples_per_run or the user's storage quota, busy past a
  // count or the live trace budget, unavailable while the writer's backlog is above its
  // high-water mark), stores the run (outcome running, rig "sim:<preset>"), reserves its trace
  // and returns the session, created (not started) unless start is true.
  std::shared_ptr<LabSession> create(const User& owner, config::Experiment experiment, bool start);
  // The same from a document, parsed with session_parse_options() (throws config::ConfigError).
  std::shared_ptr<LabSession> create(const User& owner, const nlohmann::json& document, bool start);
  // How the sessions' documents are read: the simulated rig's extra plant parameters, and
  // max_session_s as the longest duration.
  config::ParseOptions session_parse_options() const;

  // A session on a physical rig (rig_manager.h), on the plant its RigDevice made for the parsed
  // experiment: the run is stored with rig = rig_id, and the viewers' hello gives rig_range as
  // the command range. The scheduler does not step it: the rig's thread calls start_external()
  // once the session is running and then step_external() until it returns false.
  struct ExternalPlant {
    std::unique_ptr<control::Plant> plant;
    std::string rig_id;
    std::pair<double, double> command_range;
    std::function<nlohmann::json()> extra_metrics;   // the rig's counters, merged into the run's metrics
  };
  std::shared_ptr<LabSession> create_external(const User& owner, config::Experiment experiment, ExternalPlant external,
                                              bool start);
  // The rig's thread: takes the first measurement (the rig's sample 0). Returns false (the
  // session has ended, with outcome fault and the reason when the rig failed).
  bool start_external(LabSession& s);
  // One sample of an external session: waits (without the session's lock) for the rig's next
  // sample, then applies what was asked meanwhile. Returns false once the session has ended
  // (completed, stopped, or fault with the rig's reason).
  bool step_external(LabSession& s);
  // While an external session waits to be started: stops it after idle_timeout_s untouched.
  // Returns false once it has ended.
  bool idle_external(LabSession& s);
  // Ends an external session from the rig's side (the rig went away before it started, say).
  void fault_external(LabSession& s, const std::string& reason);
  std::shared_ptr<LabSession> find(const std::string& id);
  std::vector<std::shared_ptr<LabSession>> list(std::optional<std::int64_t> owner_id);

  // The control interface of a session. Each answers at once and throws DomainError (conflict) when
  // the session is not in a state that allows it. stop() returns the session's status with
  // stop_at_sample, the sample at which the stop takes effect; change() (LiveRun's changes,
  // recorded in the run) returns the recorded change with "sample", where it takes effect, and
  // "requested_at_sample", the sample the session had reached; it throws config::ConfigError for
  // a bad change and DomainError (busy) with too many changes waiting for a rig.
  void start(LabSession& s);
  void pause(LabSession& s);
  void resume(LabSession& s);
  nlohmann::json stop(LabSession& s, const std::string& reason = "stopped by user");
  nlohmann::json change(LabSession& s, const nlohmann::json& change);
  // Registers a viewer; returns the hello message (columns, sample time, state, next_sample:
  // the first sample the viewer's frames hold) the viewer must be sent first.
  nlohmann::json add_viewer(LabSession& s, std::weak_ptr<Viewer> viewer);

  // Stops every live session and drains the store queue (used at shutdown).
  void shutdown();
  // Blocks until every queued store job is done (tests, shutdown).
  void drain_store();
  const TraceBudget& trace_budget() const { return budget_; }

 private:
  std::shared_ptr<LabSession> admit(const User& owner, std::shared_ptr<LabSession> s, bool start,
                                    const std::string& rig);
  void scheduler_loop(size_t index);
  void watch_external(LabSession& s, std::chrono::steady_clock::time_point now);
  // The writer gave up a chunk of the session's trace (StoreWriter::Job::on_lost).
  static void storage_lost(LabSession& s, const std::string& error, std::int64_t first_sample);
  // With s.mutex_ held:
  void advance(LabSession& s, std::chrono::steady_clock::time_point now);
  void send_frame(LabSession& s, std::chrono::steady_clock::time_point now);
  void flush(LabSession& s);
  void finish(LabSession& s, SessionState state, const std::string& reason);
  void broadcast(LabSession& s, std::shared_ptr<const std::string> message, bool binary);
  void add_event(LabSession& s, nlohmann::json event);
  void note_events(LabSession& s, long sample);
  void record_change(LabSession& s, PreparedChange&& change, long sample);
  // The rig's thread, between two samples: publishes the sample and applies what was asked.
  // Returns false once the session has ended.
  bool between_samples(LabSession& s);

  Store& store_;
  ServerOptions options_;
  ServerMetrics& metrics_;
  TraceBudget budget_;
  StoreWriter writer_;   // the store's writes, off the loops (store_writer.h)
  std::mutex sessions_mutex_;
  std::map<std::string, std::shared_ptr<LabSession>> sessions_;
  std::vector<std::vector<std::shared_ptr<LabSession>>> shards_;   // per scheduler thread
  std::vector<std::unique_ptr<std::mutex>> shard_mutex_;
  size_t next_shard_ = 0;
  std::vector<std::thread> schedulers_;
  std::atomic<bool> stopping_{false};

};

}  // namespace maglev::server
