// RigManager: the physical rigs' threads, their sessions and their queues (see rig_manager.h).
#include "maglev/server/rig_manager.h"

#include "maglev/config/json_text.h"
#include "maglev/control/version.h"
#include "maglev/server/station_store.h"
#include "maglev/server/wall_clock.h"
#include "station_source.h"
#include "thread_name.h"

#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <pthread.h>
#include <sched.h>
#include <mutex>
#include <optional>
#include <set>
#include <thread>

namespace maglev::server {

using nlohmann::json;
using clock_type = std::chrono::steady_clock;

namespace {

bool same_experiment(const json& a, const json& b) {
  for (const char* k : {"plant", "controller", "reference", "sample_time_s", "duration_s"})
    if (a.value(k, json()) != b.value(k, json())) return false;
  return true;
}

// What the store keeps of a rig: whether it is in service, and its queue.
std::string stored_state(bool in_service, const RigQueue& q, clock_type::time_point now, std::int64_t now_ms) {
  return json{{"in_service", in_service}, {"queue", q.snapshot(now, now_ms)}}.dump();
}

void log_line(const std::string& line) { std::fprintf(stderr, "maglev-lab: %s\n", line.c_str()); }

}  // namespace

struct RigManager::Rig {
  rig::RigConfig config;
  mutable std::mutex mutex;                 // everything below
  // Its station: this server's own (station_id kOwnStation, no name: the rig's id is its own)
  // or a rig station's (the id is rig@station), its id there, and its state as it reported it.
  std::int64_t station_id = 0;
  std::string station, local_id;
  bool station_up = false;
  std::string station_reason = "its rig station has not connected since the lab server started";
  // Its station runs another maglev-lab than this server: the station would parse the
  // experiment with other code, so the rig takes no session (why, or "").
  std::string version_mismatch;
  json remote = json::object();
  bool in_service = true;
  RigQueue queue;
  std::shared_ptr<LabSession> session;      // the live session on the rig, if any
  clock_type::time_point refreshed{};       // when queue and in_service were last read from the store
  std::string store_trouble;                // the last store failure of the background refresh ("" none)

  Rig(rig::RigConfig c, double idle_s) : config(std::move(c)), queue(config.slot_s, idle_s) {}
  bool own() const { return station.empty(); }
  // The rig's sessions run on this server: its own, or a station whose link it holds.
  bool here() const { return own() || station_up; }
  bool online() const { return station_up && version_mismatch.empty() && remote.value("state", "offline") != "offline"; }
  std::string offline_reason() const {
    if (!station_up) return station_reason;
    if (!version_mismatch.empty()) return version_mismatch;
    const std::string why = remote.value("reason", "");
    return why.empty() ? "offline at its rig station " + station : why;
  }
  // The rig's own numbers: its firmware, sample period and command range (null while unknown).
  json reported(const char* key) const {
    if (!remote.contains(key) || remote[key].is_null() || (remote[key].is_string() && remote[key] == "")) return nullptr;
    return remote[key];
  }
};

RigManager::RigManager(std::vector<rig::RigConfig> rigs, SessionManager& sessions, Store& store,
                       const ServerOptions& options)
    : sessions_(sessions), store_(store), options_(options), hub_(store, sessions.writer()) {
  // The rigs of this server's own rig file run on a rig station in this process: the same
  // runner as `maglev-lab rig-station`'s, linked to the hub by function calls instead of a
  // WebSocket. Its spool is a file beside the database.
  if (!rigs.empty()) {
    std::vector<rig::RigConfig> configs = rigs;
    for (auto& c : rigs) {
      auto r = std::make_unique<Rig>(c, options_.rig_idle_s);
      r->station_id = kOwnStation;
      r->local_id = c.id;
      rigs_.push_back(std::move(r));
    }
    StationRunnerOptions ro;
    ro.spool = options_.database == ":memory:" ? std::filesystem::path(":memory:")
                                               : std::filesystem::path(options_.database + ".rig-spool");
    ro.sample_timeout_periods = options_.rig_sample_timeout_periods;
    ro.realtime_priority = options_.rig_realtime_priority;
    ro.server_silence_s = 0;   // a link of function calls cannot go silent
    ro.log = [](const std::string& line) { std::fprintf(stderr, "maglev-lab: %s\n", line.c_str()); };
    own_station_ = std::make_unique<StationRunner>(std::move(configs), ro);
    StationHello hello;
    hello.protocol = kStationProtocol;
    hello.rigs = own_station_->rig_list();
    station_connected(kOwnStation, "", hello, 1, [runner = own_station_.get()](std::string text) {
      if (const std::string why = runner->on_message(text); !why.empty())
        std::fprintf(stderr, "maglev-lab: this server's rig station refused %s\n", why.c_str());
    });
    own_station_->link_up([this](std::string text) {
      std::string why;
      try {
        why = station_message(kOwnStation, 1, text);
      } catch (const std::exception& e) {
        why = std::string("internal error: ") + e.what();
      }
      if (!why.empty())
        std::fprintf(stderr, "maglev-lab: a message of this server's rig station was refused: %s\n",
                     config::excerpt(why, 300).c_str());
    });
  }
  // The registered stations' rigs, offline until their station connects (from its last hello).
  load_stations();
  housekeeping_ = std::thread([this] { housekeeping(); });
}

RigManager::~RigManager() { shutdown(); }

void RigManager::load_stations() {
  try {
    for (const auto& st : store_.stations().list_stations()) {
      if (st.revoked_at_ms || st.last_hello.empty()) continue;
      try {
        const StationHello h = parse_station_hello(st.last_hello);
        std::lock_guard lock(rigs_mutex_);
        for (const auto& rig : h.rigs) station_rig(st.id, st.name, rig["id"], rig["preset"]);
      } catch (const std::exception&) {
        // a hello this version does not read: its rigs appear when the station connects
      }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "maglev-lab: the rig stations could not be read: %s\n", config::excerpt(e.what(), 300).c_str());
  }
}

void RigManager::shutdown() {
  if (stopping_.exchange(true)) return;
  if (housekeeping_.joinable()) housekeeping_.join();
  // Its own rigs' runs end stopped, the rigs go safe, and their ends are stored (the in-process
  // link stays up until the runner has sent them). A rig station elsewhere sees its link go with
  // the server's network and ends its runs after its grace period; it uploads them to the
  // server when it is back.
  if (own_station_) own_station_->shutdown("server shut down");
  // Their ends are queued: stored before the hub goes (its acks reach the runner, which is
  // still here); later sends go nowhere.
  sessions_.writer().drain();
  hub_.close_all();
}

std::vector<RigManager::Rig*> RigManager::all_rigs() const {
  std::lock_guard lock(rigs_mutex_);
  std::vector<Rig*> out;
  for (const auto& r : rigs_) out.push_back(r.get());
  return out;
}

RigManager::Rig& RigManager::find(const std::string& id) {
  std::lock_guard lock(rigs_mutex_);
  for (auto& r : rigs_)
    if (r->config.id == id) return *r;
  throw DomainError(ErrorKind::not_found, "no physical rig '" + config::excerpt(id) + "' on this server (GET /api/rigs lists them)");
}

bool RigManager::has(const std::string& id) const {
  std::lock_guard lock(rigs_mutex_);
  for (const auto& r : rigs_)
    if (r->config.id == id) return true;
  return false;
}

std::vector<std::string> RigManager::own_rig_ids() const {
  std::lock_guard lock(rigs_mutex_);
  std::vector<std::string> out;
  for (const auto& r : rigs_)
    if (r->own()) out.push_back(r->config.id);
  return out;
}

json RigManager::describe_locked(const Rig& r, const User& viewer) const {
  const auto now = clock_type::now();
  const bool staff = viewer.role != Role::student;
  const auto holder = r.queue.holder();
  const bool remote_busy = r.remote.value("state", "") == "busy";
  std::string state = !r.in_service ? "out_of_service" : !r.online() ? "offline" : (r.session || holder || remote_busy) ? "busy" : "online";
  json j = {{"id", r.config.id},
            {"station", r.own() ? json(nullptr) : json(r.station)},
            {"preset", r.config.preset},
            {"description", r.config.description},
            {"state", state},
            {"reason", r.online() ? "" : r.offline_reason()},
            {"in_service", r.in_service},
            {"firmware", r.reported("firmware")},
            {"sample_time_s", r.reported("sample_time_s")},
            {"command_min", r.reported("command_min")},
            {"command_max", r.reported("command_max")},
            {"slot_s", r.config.slot_s},
            {"gating", r.config.gating},
            {"you_hold", holder && holder->user_id == viewer.id},
            {"holder", holder ? json(staff || holder->user_id == viewer.id ? holder->username : "another user") : json(nullptr)},
            {"slot_remaining_s", r.queue.slot_remaining_s(now)},
            {"queue_length", r.queue.waiting().size()},
            {"position", r.queue.position(viewer.id)},
            {"estimated_wait_s", r.queue.estimated_wait_s(viewer.id, now)}};
  const bool sees_session = r.session && (staff || r.session->owner_id() == viewer.id);
  j["session_id"] = sees_session ? json(r.session->id()) : json(nullptr);
  if (staff) {
    json q = json::array();
    for (const auto& e : r.queue.waiting()) q.push_back(e.username);
    j["queue"] = q;
    j["device"] = r.own() ? json(r.config.device) : json(nullptr);
    if (r.own() && own_station_)
      if (json link = own_station_->rig_link(r.local_id); !link.is_null()) j["link"] = std::move(link);
  }
  return j;
}

json RigManager::list(const User& viewer) {
  json out = json::array();
  for (Rig* r : all_rigs()) {
    std::lock_guard lock(r->mutex);
    settle(*r, true);
    out.push_back(describe_locked(*r, viewer));
  }
  return out;
}

json RigManager::describe(const User& viewer, const std::string& rig_id) {
  Rig& r = find(rig_id);
  std::lock_guard lock(r.mutex);
  settle(r, true);
  return describe_locked(r, viewer);
}

json RigManager::join(const User& user, const std::string& rig_id) {
  Rig& r = find(rig_id);
  std::lock_guard lock(r.mutex);
  settle(r, true);
  change(r, [&] {
    if (!r.in_service) throw DomainError(ErrorKind::conflict, "rig " + rig_id + " is out of service; its queue is closed");
    r.queue.join(user.id, user.username, clock_type::now());
  });
  return describe_locked(r, user);
}

void RigManager::refresh(Rig& r, bool fresh) {
  const auto now = clock_type::now();
  if (!fresh && now - r.refreshed < std::chrono::seconds(1)) return;
  const std::string stored = store_.stations().rig_queue(r.config.id);
  r.refreshed = now;
  if (stored.empty()) return;   // nothing stored yet: this server's copy is the state
  try {
    const json j = json::parse(stored);
    RigQueue q = r.queue;
    q.restore(j.at("queue"), clock_type::now(), unix_ms());   // the two clocks read together, after the read
    const bool in_service = j.at("in_service").get<bool>();
    r.queue = std::move(q);
    r.in_service = in_service;
  } catch (const std::exception& e) {
    // Unreadable (another version's, or damaged): the next change writes this server's copy over it.
    log_line("rig " + r.config.id + ": its stored queue is not read (" + config::excerpt(e.what(), 200) +
             "); the next change stores this server's");
  }
}

void RigManager::change(Rig& r, const std::function<void()>& edit) {
  const RigQueue queue = r.queue;
  const bool in_service = r.in_service;
  try {
    const auto now = clock_type::now();
    const std::int64_t now_ms = unix_ms();
    store_.stations().update_rig_queue(
        r.config.id,
        [&](const std::string& stored) {
          r.queue = queue;
          r.in_service = in_service;
          if (!stored.empty()) {
            try {
              const json j = json::parse(stored);
              r.queue.restore(j.at("queue"), now, now_ms);
              r.in_service = j.at("in_service").get<bool>();
            } catch (const std::exception&) {
              r.queue = queue;   // unreadable: this server's copy replaces it
              r.in_service = in_service;
            }
          }
          const std::string before = stored_state(r.in_service, r.queue, now, now_ms);
          edit();
          const std::string after = stored_state(r.in_service, r.queue, now, now_ms);
          return after == before && !stored.empty() ? stored : after;
        },
        now_ms);
    r.refreshed = now;
  } catch (...) {
    r.queue = queue;
    r.in_service = in_service;
    throw;
  }
}

void RigManager::settle(Rig& r, bool fresh) {
  refresh(r, fresh);
  const auto now = clock_type::now();
  std::vector<RigQueue::Release> released;
  if (r.session && !r.session->live()) {
    // Its holder is idle from now, on whichever server (the station may be gone meanwhile); the
    // browser gone (no viewer for rig_viewer_timeout_s): its holder has left, the slot goes on.
    // r.session goes only once that is stored (a store failure tries again at the next round).
    const auto s = r.session;
    change(r, [&] {
      r.queue.set_active(false, now);
      if (s->end_reason().rfind("no viewer", 0) == 0)
        if (auto rel = r.queue.leave(s->owner_id(), now)) released.push_back(*rel);
    });
    r.session.reset();
  }
  // The rig's sessions run here and none does: its holder is idle from now (the session ended,
  // or ran on a server that has died).
  if (r.here() && !r.session && r.queue.active()) change(r, [&] { r.queue.set_active(false, now); });
  if (RigQueue probe = r.queue; probe.expire(now))
    change(r, [&] {
      if (auto rel = r.queue.expire(now)) released.push_back(*rel);
    });
  for (const auto& rel : released) release(r, rel);
  // The slot of the session's owner ended on another server: the session ends here.
  if (r.session && r.session->live()) {
    const auto holder = r.queue.holder();
    const std::int64_t owner = r.session->owner_id();
    if (!holder || holder->user_id != owner) {
      const auto last = r.queue.last_release();
      release(r, {owner, last && last->user_id == owner ? last->reason : "the slot was ended on another lab server"});
    }
  }
}

void RigManager::release(Rig& r, const RigQueue::Release& why) {
  if (r.session && r.session->owner_id() == why.user_id) {
    auto s = r.session;
    // stop() answers at once: the rig thread ends the session at the rig's next sample and
    // makes the rig safe.
    try {
      s->stop("rig slot ended: " + why.reason);
    } catch (const DomainError&) {
      // it had ended already
    }
  }
}

json RigManager::leave(const User& user, const std::string& rig_id) {
  Rig& r = find(rig_id);
  std::lock_guard lock(r.mutex);
  settle(r, true);
  std::optional<RigQueue::Release> rel;
  change(r, [&] {
    if (r.queue.position(user.id) < 0) throw DomainError(ErrorKind::conflict, "you are not in the queue of rig " + rig_id);
    rel = r.queue.leave(user.id, clock_type::now());
  });
  if (rel) release(r, *rel);
  return describe_locked(r, user);
}

json RigManager::end_slot(const User& instructor, const std::string& rig_id) {
  if (instructor.role == Role::student) throw DomainError(ErrorKind::forbidden, "this needs the instructor role");
  Rig& r = find(rig_id);
  std::lock_guard lock(r.mutex);
  settle(r, true);
  std::optional<RigQueue::Release> rel;
  change(r, [&] {
    rel = r.queue.end_slot(clock_type::now(), "ended by " + instructor.username);
    if (!rel) throw DomainError(ErrorKind::conflict, "nobody holds rig " + rig_id + " now");
  });
  release(r, *rel);
  return describe_locked(r, instructor);
}

json RigManager::set_in_service(const User& instructor, const std::string& rig_id, bool in_service) {
  if (instructor.role == Role::student) throw DomainError(ErrorKind::forbidden, "this needs the instructor role");
  Rig& r = find(rig_id);
  std::lock_guard lock(r.mutex);
  settle(r, true);
  std::optional<RigQueue::Entry> holder;
  change(r, [&] {
    holder.reset();
    if (!in_service && r.in_service) {
      holder = r.queue.holder();
      r.queue.clear(clock_type::now(), "rig taken out of service by " + instructor.username);
    }
    r.in_service = in_service;
  });
  if (holder) release(r, {holder->user_id, "rig taken out of service by " + instructor.username});
  return describe_locked(r, instructor);
}

bool RigManager::passed_gating(const User& user, const json& expanded, const std::string& preset) {
  RunQuery q;
  q.owner_id = user.id;
  q.preset = preset;
  q.outcome = "completed";
  q.limit = 1000;
  for (const auto& run : store_.list_runs(q).runs) {
    if (run.rig.rfind("sim:", 0) != 0) continue;
    if (!run.metrics.is_object() || run.metrics.value("contact_events", 1.0) != 0.0) continue;
    auto detail = store_.get_run(run.id);
    if (detail && same_experiment(detail->document, expanded)) return true;
  }
  return false;
}

std::shared_ptr<LabSession> RigManager::create_session(const User& user, const std::string& rig_id,
                                                       config::Experiment experiment, bool start) {
  Rig& r = find(rig_id);
  std::unique_lock lock(r.mutex);
  settle(r, true);
  if (!r.in_service) throw DomainError(ErrorKind::conflict, "rig " + rig_id + " is out of service");
  const auto holder = r.queue.holder();
  if (!holder || holder->user_id != user.id)
    throw DomainError(ErrorKind::conflict, "rig " + rig_id + ": you do not hold its slot (POST /api/rigs/" + rig_id +
                                "/queue asks for it; position " + std::to_string(r.queue.position(user.id)) + ")");
  if (!r.online()) throw DomainError(ErrorKind::conflict, "rig " + rig_id + " is offline: " + r.offline_reason());
  if (r.session) throw DomainError(ErrorKind::conflict, "rig " + rig_id + " already runs a session (" + r.session->id() + ")");
  {
    // The loop runs on the rig's station (StationSource): this server's own, or a rig station's.
    if (r.remote.value("state", "") == "busy")
      throw DomainError(ErrorKind::conflict, "rig " + rig_id + " is busy at its station (a run there is ending)");
    const json period = r.reported("sample_time_s");
    const json lo = r.reported("command_min"), hi = r.reported("command_max");
    if (!period.is_number() || !lo.is_number() || !hi.is_number())
      throw DomainError(ErrorKind::conflict, "rig " + rig_id + " has not reported its sample time and range yet");
    if (experiment.plant.preset != r.config.preset)
      throw config::ConfigError({{"plant.preset", experiment.plant.preset, "rig " + rig_id + " is a " + r.config.preset + " rig"}});
    if (std::abs(experiment.sample_time_s - period.get<double>()) > 0.5e-6)
      throw config::ConfigError({{"sample_time_s", std::to_string(experiment.sample_time_s),
                                  "rig " + rig_id + " samples every " + std::to_string(period.get<double>()) +
                                      " s; the experiment must use that sample time"}});
    if (r.config.gating) {
      lock.unlock();
      const bool ok = passed_gating(user, experiment.document, experiment.plant.preset);
      lock.lock();
      if (!ok)
        throw DomainError(ErrorKind::forbidden, "rig " + rig_id + " needs a completed run of this same experiment on the simulated twin "
                                    "without contact events first: run it on the twin, then on the rig");
      if (r.session || !r.online()) throw DomainError(ErrorKind::conflict, "rig " + rig_id + " became busy or offline; try again");
    }
    auto source = std::make_unique<StationSource>(hub_, r.station_id, r.config.id, r.local_id, experiment.sample_time_s,
                                                  std::pair{lo.get<double>(), hi.get<double>()});
    // The slot is taken in the store first: it may have ended on another server meanwhile.
    change(r, [&] {
      const auto h = r.queue.holder();
      if (!r.in_service || !h || h->user_id != user.id)
        throw DomainError(ErrorKind::conflict, "rig " + rig_id + ": your slot ended meanwhile");
      r.queue.set_active(true, clock_type::now());
    });
    std::shared_ptr<LabSession> s = sessions_.create(user, std::move(experiment), std::move(source), false);
    r.session = s;
    lock.unlock();
    if (start) s->start();
    return s;
  }

}

// ---------------------------------------------------------------- the rig stations' rigs

RigManager::Rig* RigManager::station_rig(std::int64_t station_id, const std::string& station, const std::string& rig,
                                         const std::string& preset) {
  const std::string id = station.empty() ? rig : rig + kStationRigSeparator + station;
  std::size_t of_station = 0;
  for (auto& r : rigs_) {
    if (r->config.id == id) return r.get();
    if (r->station_id == station_id) ++of_station;
  }
  // A station's rigs stay listed for good (offline once it no longer has them): at most 64.
  if (of_station >= 64) return nullptr;
  rig::RigConfig c;
  c.id = id;
  c.preset = preset;
  c.description = "rig " + rig + " of rig station " + station;
  auto r = std::make_unique<Rig>(std::move(c), options_.rig_idle_s);
  r->station_id = station_id;
  r->station = station;
  r->local_id = rig;
  rigs_.push_back(std::move(r));
  return rigs_.back().get();
}

void RigManager::station_connected(std::int64_t station_id, const std::string& name, const StationHello& hello,
                                   std::uint64_t serial, StationHub::Send send) {
  {
    std::lock_guard lock(stations_mutex_);
    station_links_[station_id] = {serial, name};
  }
  hub_.connected(station_id, name, serial, std::move(send));
  std::vector<Rig*> of_station;
  {
    std::lock_guard lock(rigs_mutex_);
    for (const auto& rig : hello.rigs) station_rig(station_id, name, rig["id"], rig["preset"]);
    for (auto& r : rigs_)
      if (r->station_id == station_id) of_station.push_back(r.get());
  }
  for (Rig* r : of_station) {
    std::lock_guard lock(r->mutex);
    r->station_up = true;
    r->remote = {{"state", "offline"}, {"reason", "waiting for its rig station's report"}};
    r->version_mismatch = hello.software == software_version() || station_id == kOwnStation
                              ? std::string()
                              : "its rig station " + name + " runs maglev-lab " + hello.software + " and this server " +
                                    software_version() + ": the station would read the experiment with other code; "
                                    "update one of them";
  }
}

std::string RigManager::station_message(std::int64_t station_id, std::uint64_t serial, const std::string& text) {
  StationMessage m;
  try {
    m = parse_station_message(text);
  } catch (const std::invalid_argument& e) {
    return std::string("a message is refused: ") + e.what();
  }
  std::string name;
  {
    std::lock_guard lock(stations_mutex_);
    auto it = station_links_.find(station_id);
    if (it == station_links_.end() || it->second.first != serial) return "";   // a replaced link's
    name = it->second.second;
  }
  if (m.type != StationMessage::Type::rigs) return hub_.message(station_id, serial, m);
  // The state of its rigs: those it names, and offline those it no longer has.
  std::vector<std::pair<Rig*, json>> updates;
  {
    std::lock_guard lock(rigs_mutex_);
    std::set<std::string> named;
    for (const auto& rig : m.rigs) {
      Rig* r = station_rig(station_id, name, rig["id"], rig["preset"]);
      if (!r) return "a rig station has at most 64 rigs";
      named.insert(r->config.id);
      updates.emplace_back(r, rig);
    }
    for (auto& r : rigs_)
      if (r->station_id == station_id && !named.count(r->config.id))
        updates.emplace_back(r.get(), json{{"state", "offline"}, {"reason", "not in its rig station's rig file now"}});
  }
  for (auto& [r, state] : updates) {
    std::lock_guard lock(r->mutex);
    r->station_up = true;
    r->remote = state;
    r->config.gating = state.value("gating", false);   // its station's rig file says
  }
  return "";
}

void RigManager::station_gone(std::int64_t station_id, std::uint64_t serial, const std::string& reason) {
  {
    std::lock_guard lock(stations_mutex_);
    auto it = station_links_.find(station_id);
    if (it == station_links_.end() || it->second.first != serial) return;
    station_links_.erase(it);
  }
  hub_.gone(station_id, serial, reason);
  for (Rig* r : all_rigs()) {
    if (r->station_id != station_id) continue;
    std::lock_guard lock(r->mutex);
    {
      std::lock_guard links(stations_mutex_);   // a newer link came meanwhile: its rigs stay up
      if (station_links_.count(station_id)) continue;
    }
    r->station_up = false;
    r->station_reason = "its rig station " + r->station + " is offline: " + config::excerpt(reason, 200);
  }
}

void RigManager::housekeeping() {
  name_this_thread("mlab-stations");
  auto stations_read = clock_type::now();
  while (!stopping_) {
    // Stations registered, or first linked to another server, since: their rigs are listed
    // here too (offline here; GET /api/rigs shows them as their link's holder does).
    if (clock_type::now() - stations_read > std::chrono::seconds(5)) {
      load_stations();
      stations_read = clock_type::now();
    }
    for (Rig* r : all_rigs()) {
      std::lock_guard lock(r->mutex);
      try {
        settle(*r, false);
        r->store_trouble.clear();
      } catch (const std::exception& e) {
        // Said once until it clears: the rig keeps its copy, and the next round tries again.
        if (std::string why = config::excerpt(e.what(), 300); why != r->store_trouble) {
          log_line("rig " + r->config.id + ": its queue could not be kept in the store: " + why);
          r->store_trouble = why;
        }
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
}

}  // namespace maglev::server
