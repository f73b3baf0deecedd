// Real-time lab sessions: each runs the core's Loop on a simulated rig paced by the wall clock,
// streams its samples to WebSocket viewers and writes its run to the Store.
//
// Pacing. Scheduler threads (options.scheduler_threads) wake every millisecond; at each pass a
// running session computes every sample whose time has come (sample k is due at
// t0 + k·Ts of running time), so a late pass catches up without skipping a sample and a sample
// time under 1 ms is computed in bursts of at most one millisecond. A sample computed more than
// max(Ts, 1 ms) after its due time counts one late tick (per run and in /metrics).
//
// Streaming. At the frame rate (default 50/s) every sample since the last frame goes, as one
// binary frame, to every viewer (docs/streaming.md); events go as JSON text messages just before
// the frame that holds their sample. A viewer's send queue is bounded: when it is full the frame
// is dropped for that viewer only and counted; the session never waits for a viewer.
//
// Storage. Samples are flushed to the Store every half second through one writer thread
// (never a network thread), which commits everything queued in one transaction
// (Store::write_batch), so a crash loses at most the last second of a run.
#pragma once

#include "maglev/server/live_run.h"
#include "maglev/server/options.h"
#include "maglev/server/server_metrics.h"
#include "maglev/server/store.h"

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace maglev::server {

// Something that receives a session's messages (a WebSocket session). send() is called with the
// session's lock held, from a scheduler thread: it must not block (queue and return).
class Viewer {
 public:
  virtual ~Viewer() = default;
  // binary: a sample frame; else a JSON text message. Returns false when the frame was dropped.
  virtual bool send(std::shared_ptr<const std::string> message, bool binary) = 0;
  // The session ended: the viewer may close after its queue drains.
  virtual void finish() = 0;
};

enum class SessionState { created, running, paused, completed, stopped, fault, aborted };
const char* to_string(SessionState state);

class SessionError : public std::runtime_error {
 public:
  SessionError(int status, std::string message) : std::runtime_error(std::move(message)), status_(status) {}
  int status() const { return status_; }   // the HTTP status that reports it

 private:
  int status_;
};

class LabSession {
 public:
  const std::string& id() const { return id_; }
  std::int64_t owner_id() const { return owner_id_; }
  std::int64_t run_id() const { return run_id_; }
  // {id, run_id, state, preset, controller_type, samples_done, samples_total, t_s, late_ticks,
  //  viewers, reference, controller, outcome/reason when ended}
  nlohmann::json status();
  SessionState state();
  std::string end_reason();   // "" until the session has ended
  bool on_physical_rig() const { return external_; }

 private:
  friend class SessionManager;
  std::string id_;
  std::int64_t owner_id_ = 0;
  std::int64_t run_id_ = 0;
  std::mutex mutex_;
  std::unique_ptr<LiveRun> run_;
  SessionState state_ = SessionState::created;
  std::string reason_;
  std::chrono::steady_clock::time_point t0_{};            // running-time origin (pauses shift it)
  std::chrono::steady_clock::time_point paused_at_{};
  std::chrono::steady_clock::time_point last_action_{};
  std::chrono::steady_clock::time_point next_frame_{};
  std::chrono::steady_clock::time_point next_flush_{};
  std::chrono::steady_clock::time_point ended_at_{};
  long frame_from_ = 0;       // first sample not yet sent in a frame
  long flushed_to_ = 0;       // first sample not yet written to the store
  std::int64_t late_ticks_ = 0;
  long contacts_seen_ = 0;
  bool saturated_ = false;
  int saturated_col_ = -1;
  nlohmann::json pending_events_ = nlohmann::json::array();
  std::vector<std::weak_ptr<Viewer>> viewers_;
  std::vector<std::string> columns_;
  // A session on a physical rig: its plant is paced by the rig's samples, so the scheduler does
  // not step it; the rig's own thread does (SessionManager::start_external/step_external).
  // The scheduler never takes an external session's lock while it runs (a normal thread that
  // a busy machine preempts with the lock held would stall the rig's real-time thread): it
  // reads finished_ instead, set once the session has ended.
  bool external_ = false;
  std::atomic<bool> finished_{false};
  std::string rig_id_;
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

  // Parses the document (throws config::ConfigError), checks the limits (throws SessionError
  // 429 or 400), stores the run (outcome running) and returns the session, created (not
  // started) unless start is true.
  std::shared_ptr<LabSession> create(const User& owner, const nlohmann::json& document, bool start);
  // The same on a physical rig (rig_manager.h): make_plant builds the rig's driver from the
  // parsed experiment (and may throw config::ConfigError or SessionError); the run is stored
  // with rig = rig_id. The scheduler does not step it: the rig's thread calls start_external()
  // once the session is running and then step_external() until it returns false.
  std::shared_ptr<LabSession> create_external(
      const User& owner, const nlohmann::json& document, bool start, const std::string& rig_id,
      const std::function<std::unique_ptr<control::Plant>(const config::Experiment&)>& make_plant,
      std::function<nlohmann::json()> extra_metrics);
  // The rig's thread: takes the first measurement (the rig's sample 0). Returns false (the
  // session has ended, with outcome fault and the reason when the rig failed).
  bool start_external(LabSession& s);
  // One sample of an external session: blocks until the rig's next sample. Returns false once
  // the session has ended (completed, stopped, or fault with the rig's reason).
  bool step_external(LabSession& s);
  // While an external session waits to be started: stops it after idle_timeout_s untouched.
  // Returns false once it has ended.
  bool idle_external(LabSession& s);
  // Ends an external session from the rig's side (the rig went away before it started, say).
  void fault_external(LabSession& s, const std::string& reason);
  std::shared_ptr<LabSession> find(const std::string& id);
  std::vector<std::shared_ptr<LabSession>> list(std::optional<std::int64_t> owner_id);

  // Each throws SessionError 409 when the session is not in a state that allows it.
  void start(LabSession& s);
  void pause(LabSession& s);
  void resume(LabSession& s);
  void stop(LabSession& s, const std::string& reason = "stopped by user");
  // A live change (LiveRun::apply_change); recorded in the run. Returns the recorded change
  // with the sample it takes effect at. Throws config::ConfigError or SessionError 409.
  nlohmann::json change(LabSession& s, const nlohmann::json& change);
  // Registers a viewer; returns the hello message (columns, sample time, state) the viewer
  // must be sent first. Frames start with the next frame of the session.
  nlohmann::json add_viewer(LabSession& s, std::weak_ptr<Viewer> viewer);

  // Stops every live session and drains the store queue (used at shutdown).
  void shutdown();
  // Blocks until every queued store job is done (tests, shutdown).
  void drain_store();

 private:
  std::shared_ptr<LabSession> admit(const User& owner, std::shared_ptr<LabSession> s, bool start,
                                    const std::string& rig);
  void scheduler_loop(size_t index);
  void watch_external(LabSession& s, std::chrono::steady_clock::time_point now);
  void writer_loop();
  void enqueue(std::function<void(Store&)> job);
  // With s.mutex_ held:
  void advance(LabSession& s, std::chrono::steady_clock::time_point now);
  void send_frame(LabSession& s, std::chrono::steady_clock::time_point now);
  void flush(LabSession& s);
  void finish(LabSession& s, SessionState state, const std::string& reason);
  void broadcast(LabSession& s, std::shared_ptr<const std::string> message, bool binary);
  void add_event(LabSession& s, nlohmann::json event);
  void note_events(LabSession& s, long sample);

  Store& store_;
  ServerOptions options_;
  ServerMetrics& metrics_;
  std::mutex sessions_mutex_;
  std::map<std::string, std::shared_ptr<LabSession>> sessions_;
  std::vector<std::vector<std::shared_ptr<LabSession>>> shards_;   // per scheduler thread
  std::vector<std::unique_ptr<std::mutex>> shard_mutex_;
  size_t next_shard_ = 0;
  std::vector<std::thread> schedulers_;
  std::atomic<bool> stopping_{false};

  std::mutex queue_mutex_;
  std::condition_variable queue_cv_, drained_cv_;
  std::deque<std::function<void(Store&)>> queue_;
  bool writer_busy_ = false;
  bool writer_stop_ = false;
  std::thread writer_;
};

}  // namespace maglev::server
