// One live lab session: an experiment's run on a sample source, from created to its end.
//
// A session runs the core's Loop (through LiveRun) on the plant its SampleSource gave it, and
// owns everything that happens to that run while it is live:
//   - lifecycle: created → running ⇄ paused → completed | stopped | fault (aborted is the store's
//     word for a run a crash left behind);
//   - control: start, pause, resume, stop and live changes answer at once and say at which sample
//     they take effect (or, on a rig, that the rig's station will say);
//   - pacing: a wall-clock session (the twin) is ticked by the scheduler (scheduler.h) and takes
//     every sample whose time has come (sample k is due at t0 + k·Ts of running time; one
//     computed more than max(Ts, 1 ms) after its due time counts one late tick); a remote
//     session (a physical rig: its loop runs on the rig's station, docs/rig-station.md) records
//     the rows the station uploads (remote_rows) and sends its start, stops and changes down to
//     the station, which applies them at a sample it chooses and reports (remote_changed,
//     remote_ended);
//   - streaming: at the frame rate every sample since the last frame goes, as one binary frame
//     (frame_codec.h, docs/streaming.md), to every viewer, events as JSON just before it; a
//     viewer whose queue is full loses that frame alone;
//   - storage: a twin's samples go to the StoreWriter every half second, its changes and its end
//     as they happen; a chunk the writer gives up ends the session as a fault. A remote session's
//     run is stored from the station's upload (StationHub), not by the session.
#pragma once

#include "maglev/server/admission.h"
#include "maglev/server/domain_error.h"
#include "maglev/server/live_run.h"
#include "maglev/server/options.h"
#include "maglev/server/sample_source.h"
#include "maglev/server/scheduler.h"
#include "maglev/server/server_metrics.h"
#include "maglev/server/store.h"
#include "maglev/server/store_writer.h"

#include <atomic>
#include <chrono>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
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

// What a session uses of the server it lives in (the SessionManager's, which outlives it).
struct SessionContext {
  const ServerOptions& options;
  ServerMetrics& metrics;
  StoreWriter& writer;
};

class LabSession final : public Scheduled, public std::enable_shared_from_this<LabSession> {
 public:
  // Built, not yet admitted: nothing is reserved or stored until admit().
  LabSession(SessionContext context, config::Experiment experiment, std::unique_ptr<SampleSource> source);

  const std::string& id() const override { return id_; }
  std::int64_t owner_id() const { return owner_id_; }
  std::int64_t run_id() const { return run_id_; }
  const std::string& rig_id() const { return rig_id_; }
  // {id, run_id, state, preset, controller_type, rig, samples_done, samples_total, t_s,
  //  late_ticks, viewers, columns, reference, controller, reason when ended; stopping while a
  //  stop waits for the rig's station}
  nlohmann::json status();
  SessionState state();
  std::string end_reason();   // "" until the session has ended
  std::size_t viewer_count();   // viewers connected now
  bool live();                  // not ended yet
  // What its run will still write to the store (its planned bytes less what it has flushed).
  std::int64_t pending_store_bytes();

  // ---- admission (SessionManager): what the run would take, then the admitted session's
  // identity, run and trace lease; then prepare() reserves the trace (and a wall-clock session
  // takes its first measurement) on the caller's thread, not in the real-time loop.
  RunCost cost() const;
  RunStart run_start(std::int64_t owner_id) const;   // the run's row as the store creates it
  void admit(std::string id, std::int64_t owner_id, std::int64_t run_id, TraceBudget::Lease lease,
             std::int64_t planned_store_bytes);
  void prepare();

  // ---- control. Each answers at once and throws DomainError (conflict) when the session is not
  // in a state that allows it. stop() returns the status with stop_at_sample, the sample at
  // which the stop takes effect; change() (LiveRun's changes, recorded in the run) returns the
  // recorded change with "sample", where it takes effect, and "requested_at_sample", the sample
  // the session had reached; it throws config::ConfigError for a bad change and DomainError
  // (busy) with too many changes waiting for a rig.
  void start();
  void pause();
  void resume();
  nlohmann::json stop(const std::string& reason = "stopped by user");
  nlohmann::json change(const nlohmann::json& change);
  // Registers a viewer; returns the hello message (columns, sample time, state, next_sample: the
  // first sample the viewer's frames hold) the viewer must be sent first.
  nlohmann::json add_viewer(std::weak_ptr<Viewer> viewer);
  // The server is going down: ends the session as stopped ("server shut down"), or, while a
  // source's thread steps it, asks that thread to.
  void shut_down();

  // ---- the scheduler (Scheduled). A wall-clock session takes its due samples, ends when its
  // trace could not be stored, and stops after idle_timeout_s created or paused untouched. A
  // source-paced one is not touched (its source's thread does all that).
  void tick(time_point now) override;
  // Ended a minute ago (its run stays in the store).
  bool forgettable(time_point now) override;

  // ---- a remote session (a rig station runs its loop), from the station's link (StationHub).
  // The station's rows [first, first + count) of `columns` float64 values each, row-major,
  // little-endian: those not recorded yet are, in order (a repeated row is skipped).
  void remote_rows(std::int64_t first, std::int64_t count, std::int64_t columns, const unsigned char* data);
  // The station applied the change numbered change_seq at `sample` (as recorded), or refused it.
  void remote_changed(std::int64_t sample, const nlohmann::json& recorded, std::int64_t change_seq);
  void remote_change_refused(std::int64_t change_seq, const std::string& error);
  // The station ended the run (outcome completed | stopped | fault), with its metrics.
  void remote_ended(const std::string& outcome, const std::string& reason, const nlohmann::json& metrics);
  // The station's end of the run is stored (or the store gave it up): the stopped event goes to
  // the viewers now, as a simulated run's does once its end is stored.
  void remote_end_stored();
  // The link to its station is gone: the session ends here (fault, with the reason); the run's
  // end is stored when the station uploads it.
  void remote_lost(const std::string& reason);

 private:
  // With mutex_ held:
  bool ended() const {
    return state_ != SessionState::created && state_ != SessionState::running && state_ != SessionState::paused;
  }
  std::size_t viewer_count_locked() const;
  void advance(time_point now);
  void send_frame(time_point now);
  void flush();
  void finish(SessionState state, const std::string& reason);
  // The `stopped` event to the viewers, then their close: once (the writer calls it when the
  // run's end is stored; a station's run at once). publish_end takes the mutex.
  void publish_end(const nlohmann::json& stopped);
  void publish_end_locked(const nlohmann::json& stopped);
  void broadcast(std::shared_ptr<const std::string> message, bool binary);
  void add_event(nlohmann::json event);
  void note_events(long sample);
  void record_change(PreparedChange&& change, long sample);
  void watch_viewers(time_point now);
  // The writer gave up a chunk of the trace (StoreWriter::Job::on_lost).
  void storage_lost(const std::string& error, std::int64_t first_sample);

  SessionContext ctx_;
  std::unique_ptr<SampleSource> source_;
  const bool remote_;   // a rig station runs its loop: the station's upload stores the run
  const std::string rig_id_;
  const std::optional<std::pair<double, double>> rig_range_;   // the source's own command range
  std::unique_ptr<LiveRun> run_;
  std::vector<std::string> columns_;
  int saturated_col_ = -1;

  // Set once by admit(), before anyone else sees the session.
  std::string id_;
  std::int64_t owner_id_ = 0;
  std::int64_t run_id_ = 0;
  std::int64_t planned_store_bytes_ = 0;   // the run's document and full trace

  std::mutex mutex_;   // everything below
  TraceBudget::Lease trace_lease_;
  std::int64_t flushed_bytes_ = 0;   // trace bytes handed to the writer so far
  SessionState state_ = SessionState::created;
  std::string reason_;
  time_point t0_{};   // running-time origin (pauses shift it)
  time_point paused_at_{};
  time_point last_action_{};
  time_point next_frame_{};
  time_point next_flush_{};
  time_point ended_at_{};
  time_point viewer_seen_{};   // last time the session had a viewer
  long published_ = 0;     // samples done, as the session's status and actions see them
  long frame_from_ = 0;    // first sample not yet sent in a frame
  long flushed_to_ = 0;    // first sample not yet written to the store
  std::int64_t late_ticks_ = 0;
  long contacts_seen_ = 0;
  bool saturated_ = false;
  nlohmann::json pending_events_ = nlohmann::json::array();
  std::vector<std::weak_ptr<Viewer>> viewers_;
  std::string storage_fault_;       // set by the writer: the run's trace could not be stored
  long storage_fault_sample_ = 0;   // from this sample on
  std::optional<std::string> stop_request_;   // a remote session's stop, sent to its station
  // A remote session: started on its station (from then on the station's upload stores the
  // run), the changes sent and not answered yet, the station's metrics of the run's end.
  bool remote_started_ = false;
  bool end_published_ = false;      // the stopped event went to the viewers (publish_end)
  bool remote_end_pending_ = false; // the station reported its end; its storing is queued
  nlohmann::json pending_stopped_;  // the stopped event waiting for that (remote_end_stored)
  std::int64_t change_seq_ = 0;
  std::size_t remote_changes_waiting_ = 0;
  nlohmann::json remote_metrics_;
};

}  // namespace maglev::server
