// The live sessions of the server (session_manager.h).
#include "maglev/server/session_manager.h"

#include "maglev/server/cluster_store.h"
#include "maglev/server/domain_error.h"
#include "maglev/server/wall_clock.h"
#include "maglev/sim/simulated_rig.h"

#include <sodium.h>

namespace maglev::server {

using nlohmann::json;

namespace {

std::string new_session_id() {
  unsigned char b[12];
  randombytes_buf(b, sizeof b);
  char hex[2 * sizeof b + 1];
  sodium_bin2hex(hex, sizeof hex, b, sizeof b);
  return std::string(hex);
}

}  // namespace

SessionManager::SessionManager(Store& store, const ServerOptions& options, ServerMetrics& metrics)
    : store_(store), options_(options), metrics_(metrics), admission_(options_),
      writer_(store, metrics, options.writer_nice),
      scheduler_(options_.scheduler_threads, [this](const Scheduled& gone) {
        {
          std::lock_guard lock(sessions_mutex_);
          sessions_.erase(gone.id());
        }
        // Forgotten here: its row in live_sessions goes too, by the writer (a scheduler thread
        // never waits for the database).
        StoreWriter::Job job;
        job.bytes = 128;
        job.run = [id = gone.id()](Store& st) { st.cluster().remove_live_session(id); };
        writer_.enqueue(std::move(job));
      }) {
  init_crypto();
}

SessionManager::~SessionManager() { shutdown(); }

void SessionManager::shutdown() {
  if (stopping_.exchange(true)) return;
  scheduler_.stop();
  std::vector<std::shared_ptr<LabSession>> all;
  {
    std::lock_guard lock(sessions_mutex_);
    for (auto& [id, s] : sessions_) all.push_back(s);
  }
  for (auto& s : all) s->shut_down();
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
  auto source = twin_source(experiment);
  return create(owner, std::move(experiment), std::move(source), start_now);
}

std::shared_ptr<LabSession> SessionManager::create(const User& owner, config::Experiment experiment,
                                                   std::unique_ptr<SampleSource> source, bool start_now) {
  const SessionContext context{options_, metrics_, writer_};
  auto s = std::make_shared<LabSession>(context, std::move(experiment), std::move(source));
  return admit(owner, std::move(s), start_now);
}

std::shared_ptr<LabSession> SessionManager::admit(const User& owner, std::shared_ptr<LabSession> s, bool start_now) {
  const RunCost cost = s->cost();
  admission_.check_run(cost);
  admission_.check_storage(
      cost, writer_.backlog_bytes(), [&] { return store_.stored_bytes(owner.id); },
      [&] {
        std::int64_t pending = 0;   // what the user's live sessions will still write
        std::lock_guard lock(sessions_mutex_);
        for (auto& [id, other] : sessions_)
          if (other->owner_id() == owner.id) pending += other->pending_store_bytes();
        return pending;
      });
  {
    std::lock_guard lock(sessions_mutex_);
    std::int64_t mine = 0, live = 0;
    for (auto& [id, other] : sessions_) {
      if (!other->live()) continue;
      ++live;
      if (other->owner_id() == owner.id) ++mine;
    }
    TraceBudget::Lease lease = admission_.admit_live(cost, live, mine);
    std::string id;
    do id = new_session_id();
    while (sessions_.count(id));
    // The per-user limit holds across the servers of the database (cluster_store.h): the
    // session is recorded as this server's before its run exists. (No server id: a session
    // manager outside a LabServer, in tests: its sessions are only here.)
    const bool clustered = !options_.server_id.empty();
    if (const auto held = clustered ? store_.cluster().add_live_session(id, options_.server_id, owner.id,
                                                                        options_.max_sessions_per_user, unix_ms())
                                    : std::nullopt)
      throw DomainError(ErrorKind::busy, "you already have " + std::to_string(*held) +
                                             " live sessions on the lab's servers (max_sessions_per_user = " +
                                             std::to_string(options_.max_sessions_per_user) + "); stop one first");
    std::int64_t run_id = 0;
    try {
      RunStart start = s->run_start(owner.id);
      start.server_id = options_.server_id;
      start.session_id = id;
      run_id = store_.create_run(start);   // throws StoreError: the lease goes
      if (clustered) store_.cluster().set_live_session_run(id, run_id);
    } catch (...) {
      try {
        if (clustered) store_.cluster().remove_live_session(id);
      } catch (const std::exception&) {
        // it counts until its server's row goes; the run was not made
      }
      throw;
    }
    s->admit(std::move(id), owner.id, run_id, std::move(lease), cost.store_bytes);
  }
  // Admitted: the trace is reserved here, on the caller's thread and outside the table's lock.
  s->prepare();
  {
    std::lock_guard lock(sessions_mutex_);
    sessions_[s->id()] = s;
    ++metrics_.sessions_live;
    ++metrics_.sessions_started;
  }
  scheduler_.add(s);
  if (start_now) s->start();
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
    if (!owner_id || s->owner_id() == *owner_id) out.push_back(s);
  return out;
}

void SessionManager::drain_store() { writer_.drain(); }

}  // namespace maglev::server
