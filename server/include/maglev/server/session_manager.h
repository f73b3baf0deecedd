// The live lab sessions of the server: where they are made, admitted, found and ended.
//
// A session (lab_session.h) is built from a parsed experiment and a SampleSource (the twin,
// sample_source.h, or a physical rig's, rig_manager.h). The manager admits it (admission.h:
// checked before anything is reserved, a refusal naming the limit), stores its run, and hands a
// wall-clock session to the scheduler (scheduler.h); a source-paced one is stepped by its
// source's thread. All of them write through one StoreWriter (store_writer.h): samples are
// flushed every half second, so a crash loses at most the last second of a run, and while the
// writer's backlog is above store_queue_high_water_bytes new sessions are refused (503); a live
// session's writes never are.
#pragma once

#include "maglev/server/admission.h"
#include "maglev/server/domain_error.h"
#include "maglev/server/lab_session.h"
#include "maglev/server/options.h"
#include "maglev/server/sample_source.h"
#include "maglev/server/scheduler.h"
#include "maglev/server/server_metrics.h"
#include "maglev/server/store.h"
#include "maglev/server/store_writer.h"

#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

namespace maglev::server {

class SessionManager {
 public:
  SessionManager(Store& store, const ServerOptions& options, ServerMetrics& metrics);
  ~SessionManager();   // stops every live session (outcome stopped, "server shut down")
  SessionManager(const SessionManager&) = delete;
  SessionManager& operator=(const SessionManager&) = delete;

  // A session of a parsed experiment on `source`: checks the limits (throws DomainError:
  // too_large past max_samples_per_run or the user's storage quota, busy past a count or the
  // live trace budget, unavailable while the writer's backlog is above its high-water mark),
  // stores the run (outcome running, rig source->rig_id()), reserves its trace and returns the
  // session, created (not started) unless start is true.
  std::shared_ptr<LabSession> create(const User& owner, config::Experiment experiment,
                                     std::unique_ptr<SampleSource> source, bool start);
  // The same on the experiment's twin.
  std::shared_ptr<LabSession> create(const User& owner, config::Experiment experiment, bool start);
  // The same from a document, parsed with session_parse_options() (throws config::ConfigError).
  std::shared_ptr<LabSession> create(const User& owner, const nlohmann::json& document, bool start);
  // How the sessions' documents are read: the simulated rig's extra plant parameters, and
  // max_session_s as the longest duration.
  config::ParseOptions session_parse_options() const;

  std::shared_ptr<LabSession> find(const std::string& id);
  std::vector<std::shared_ptr<LabSession>> list(std::optional<std::int64_t> owner_id);

  // Stops every live session and drains the store queue (used at shutdown).
  void shutdown();
  // Blocks until every queued store job is done (tests, shutdown).
  void drain_store();
  const TraceBudget& trace_budget() const { return admission_.budget(); }
  // The writer of every session's store writes (a rig station's uploads go through it too).
  StoreWriter& writer() { return writer_; }

 private:
  std::shared_ptr<LabSession> admit(const User& owner, std::shared_ptr<LabSession> s, bool start);

  Store& store_;
  ServerOptions options_;
  ServerMetrics& metrics_;
  Admission admission_;
  StoreWriter writer_;   // the store's writes, off the loops
  std::mutex sessions_mutex_;
  std::map<std::string, std::shared_ptr<LabSession>> sessions_;
  std::atomic<bool> stopping_{false};
  Scheduler scheduler_;   // last: its threads stop first
};

}  // namespace maglev::server
