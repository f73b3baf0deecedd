// The rig stations' links on the server: uploads stored and acknowledged, live sessions fed
// (station_hub.h).
#include "maglev/server/station_hub.h"

#include "maglev/config/json_text.h"
#include "maglev/server/lab_session.h"
#include "maglev/server/wall_clock.h"

#include <cstdio>

namespace maglev::server {

using nlohmann::json;

StationHub::StationHub(Store& store, StoreWriter& writer) : store_(store), writer_(writer) {}

void StationHub::connected(std::int64_t station_id, const std::string& name, std::uint64_t serial, Send send) {
  std::lock_guard lock(mutex_);
  links_[station_id] = Link{name, serial, std::move(send)};
}

void StationHub::gone(std::int64_t station_id, std::uint64_t serial, const std::string& reason) {
  std::vector<std::shared_ptr<LabSession>> lost;
  std::string name;
  {
    std::lock_guard lock(mutex_);
    auto it = links_.find(station_id);
    if (it == links_.end() || it->second.serial != serial) return;   // a newer link replaced it
    name = it->second.name;
    links_.erase(it);
    for (auto s = sessions_.begin(); s != sessions_.end();) {
      if (s->second.first == station_id) {
        if (auto live = s->second.second.lock()) lost.push_back(std::move(live));
        s = sessions_.erase(s);
      } else {
        ++s;
      }
    }
  }
  for (auto& s : lost)
    s->remote_lost("the link to rig station " + name + " was lost (" + config::excerpt(reason, 200) +
                   "): the station ends the run within its grace period and uploads it when it is back");
}

bool StationHub::send(std::int64_t station_id, std::string text) {
  Send s;
  {
    std::lock_guard lock(mutex_);
    auto it = links_.find(station_id);
    if (it == links_.end()) return false;
    s = it->second.send;
  }
  s(std::move(text));
  return true;
}

bool StationHub::connected(std::int64_t station_id) const {
  std::lock_guard lock(mutex_);
  return links_.count(station_id) > 0;
}

void StationHub::track(std::int64_t run_id, std::int64_t station_id, std::weak_ptr<LabSession> session,
                       std::int64_t samples_total, std::int64_t columns) {
  std::lock_guard lock(mutex_);
  sessions_[run_id] = {station_id, std::move(session)};
  Upload u;
  u.planned = samples_total;
  u.columns = columns;
  uploads_[{station_id, run_id}] = std::move(u);
}

void StationHub::close_all() {
  std::lock_guard lock(mutex_);
  links_.clear();
}

std::shared_ptr<LabSession> StationHub::live(std::int64_t run_id) {
  std::lock_guard lock(mutex_);
  auto it = sessions_.find(run_id);
  if (it == sessions_.end()) return nullptr;
  auto s = it->second.second.lock();
  if (!s) sessions_.erase(it);
  return s;
}

StationHub::Upload* StationHub::upload_of(std::int64_t station_id, std::int64_t run_id, std::unique_lock<std::mutex>& lock) {
  if (auto it = uploads_.find({station_id, run_id}); it != uploads_.end()) return &it->second;
  // First seen since this server started (it restarted, or the link came back after the live
  // session ended): what the store holds. No job of this upload is queued now (an entry is
  // forgotten only once its jobs are done), so the store is up to date.
  auto link = links_.find(station_id);
  if (link == links_.end()) return nullptr;
  const std::string name = link->second.name;
  lock.unlock();
  Upload u;
  bool exists = false;
  try {
    const auto detail = store_.get_run(run_id);
    exists = detail.has_value();
    // A station's runs are on rig@station; the lab server's own station's on a rig id alone.
    const std::string suffix = std::string(1, kStationRigSeparator) + name;
    const std::string rig = detail ? detail->summary.rig : std::string();
    const bool ours = name.empty() ? !rig.empty() && rig.find(kStationRigSeparator) == std::string::npos && rig.rfind("sim:", 0) != 0
                                   : rig.size() > suffix.size() && rig.compare(rig.size() - suffix.size(), suffix.size(), suffix) == 0;
    if (!detail || !ours || detail->summary.outcome != "running") {
      u.foreign = true;
    } else {
      u.rows = store_.trace_extent(run_id).rows;
      u.planned = detail->summary.samples_planned;
      u.columns = static_cast<std::int64_t>(detail->columns.size());
      for (const auto& c : detail->changes) u.changes.insert({c.sample, c.change.dump()});
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "maglev-lab: station upload of run %lld: %s\n", static_cast<long long>(run_id),
                 config::excerpt(e.what(), 300).c_str());
    lock.lock();
    return nullptr;
  }
  lock.lock();
  if (!exists) return nullptr;   // nothing is kept of a run that does not exist (it may be made later)
  return &uploads_.emplace(Key{station_id, run_id}, std::move(u)).first->second;
}

void StationHub::ack_after(StoreWriter::Job job, std::int64_t station_id, std::int64_t run_id, std::int64_t seq, bool ends,
                           std::weak_ptr<LabSession> ended) {
  // The end of a run: its viewers get the stopped event once it is stored (or given up), so that
  // a page that fetches the run then finds its outcome and metrics. The session is held from
  // the `ended` message on: a link lost meanwhile forgets it here (gone()), not its viewers.
  auto tell_viewers = [ended] {
    if (auto s = ended.lock()) s->remote_end_stored();
  };
  job.on_stored = [this, station_id, run_id, seq, ends, tell_viewers] {
    {
      std::lock_guard lock(mutex_);
      --in_flight_[station_id];
      if (ends) uploads_.erase({station_id, run_id});
    }
    send(station_id, station_ack_text(seq));
    tell_viewers();
  };
  // Nothing of it stored: the station keeps it (no ack) and sends it again after its next
  // reconnect; what was counted of the upload is read again from the store then.
  job.on_failed = [this, station_id, run_id, tell_viewers] {
    {
      std::lock_guard lock(mutex_);
      --in_flight_[station_id];
      uploads_.erase({station_id, run_id});
    }
    tell_viewers();
  };
  if (!job.run) job.run = [](Store&) {};
  if (job.run_id == 0) job.run_id = run_id;
  writer_.enqueue(std::move(job));
}

std::string StationHub::message(std::int64_t station_id, std::uint64_t serial, const StationMessage& m) {
  using T = StationMessage::Type;
  std::unique_lock lock(mutex_);
  {
    auto it = links_.find(station_id);
    if (it == links_.end() || it->second.serial != serial) return "";   // a replaced link's last words
  }
  if (in_flight_[station_id] >= kMaxInFlight)
    return "the station sends faster than the lab stores: " + std::to_string(kMaxInFlight) + " messages wait for the store";
  ++in_flight_[station_id];   // until its job is stored or fails (ack_after)
  const std::int64_t run = m.run;
  Upload* found = upload_of(station_id, run, lock);
  StoreWriter::Job job;
  if (!found || found->foreign || found->ended) {
    // A run that does not exist (deleted since), another's, or one whose end is stored: nothing
    // to store; acknowledged so that the station's spool lets it go. One it still runs is told
    // to stop.
    const bool running_there = found && found->foreign && !found->stop_sent && m.type != T::ended;
    if (running_there) found->stop_sent = true;
    lock.unlock();
    if (running_there || (!found && m.type == T::chunk))
      send(station_id, station_stop_text(run, "the lab server has no running run " + std::to_string(run)));
    ack_after(std::move(job), station_id, run, m.seq);
    return "";
  }
  Upload& u = *found;
  auto session_of = [&]() {
    lock.unlock();
    auto s = live(run);
    if (!s && m.type != T::ended) {
      // Still running at the station with nobody here to watch or stop it (the link dropped and
      // came back within the grace period, or the server restarted): it stops now (told once).
      bool first = false;
      {
        std::lock_guard again(mutex_);
        auto it = uploads_.find({station_id, run});
        if (it != uploads_.end() && !it->second.stop_sent) first = it->second.stop_sent = true;
      }
      if (first)
        send(station_id, station_stop_text(run, "the lab server has no live session for this run any more (its link was "
                                                "lost, or the server restarted): stopped, nobody could watch it"));
    }
    return s;
  };
  switch (m.type) {
    case T::rigs: break;
    case T::started: {
      session_of();
      ack_after(std::move(job), station_id, run, m.seq);
      return "";
    }
    case T::changed: {
      const bool fresh = u.changes.insert({m.sample, m.change.dump()}).second;
      if (fresh) {
        job.kind = StoreWriter::Job::Kind::change;
        job.bytes = 256;
        RunChange rc{m.sample, unix_ms(), m.change};
        job.run = [run, rc](Store& st) { st.add_change(run, rc); };
      }
      auto s = session_of();
      if (s) s->remote_changed(m.sample, m.change, m.change_seq);
      ack_after(std::move(job), station_id, run, m.seq);
      return "";
    }
    case T::change_refused: {
      auto s = session_of();
      if (s) s->remote_change_refused(m.change_seq, m.text);
      ack_after(std::move(job), station_id, run, m.seq);
      return "";
    }
    case T::chunk: {
      if (m.columns != u.columns) {
        std::fprintf(stderr, "maglev-lab: station %lld sent run %lld's rows %lld wide; its trace has %lld columns: dropped\n",
                     static_cast<long long>(station_id), static_cast<long long>(run), static_cast<long long>(m.columns),
                     static_cast<long long>(u.columns));
        lock.unlock();
        ack_after(std::move(job), station_id, run, m.seq);
        return "";
      }
      if (m.first > u.rows) {
        // Rows before it were never received: a station sends its spool in order, so this is a
        // station that lost them. Not acknowledged; the run's stored trace ends where it is.
        std::fprintf(stderr, "maglev-lab: station %lld sent run %lld's rows from %lld, stored up to %lld: refused\n",
                     static_cast<long long>(station_id), static_cast<long long>(run), static_cast<long long>(m.first),
                     static_cast<long long>(u.rows));
        --in_flight_[station_id];
        return "";
      }
      const std::int64_t end = std::min(m.first + m.count, u.planned);   // never more rows than the run has
      if (end > u.rows) {
        const std::int64_t skip = u.rows - m.first;
        auto chunk = std::make_shared<TraceChunk>();
        chunk->first_sample = u.rows;
        chunk->sample_count = end - u.rows;
        const std::size_t row_bytes = static_cast<std::size_t>(m.columns) * 8;
        const auto from = m.data.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(skip) * row_bytes);
        chunk->data.assign(from, from + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(end - u.rows) * row_bytes));
        job.kind = StoreWriter::Job::Kind::chunk;
        job.bytes = chunk->data.size();
        job.first_sample = u.rows;
        job.run = [run, chunk, end](Store& st) {
          st.append_trace_chunk(run, *chunk);
          st.update_progress(run, end, 0);
        };
        u.rows = end;
      }
      auto s = session_of();
      if (s) s->remote_rows(m.first, m.count, m.columns, m.data.data());
      ack_after(std::move(job), station_id, run, m.seq);
      return "";
    }
    case T::ended: {
      u.ended = true;
      const std::int64_t rows = u.rows;
      if (m.sample != rows)
        std::fprintf(stderr, "maglev-lab: station %lld ended run %lld at sample %lld; %lld rows were uploaded\n",
                     static_cast<long long>(station_id), static_cast<long long>(run), static_cast<long long>(m.sample),
                     static_cast<long long>(rows));
      RunFinish f{m.outcome, m.text, m.metrics, rows, 0, unix_ms()};
      job.kind = StoreWriter::Job::Kind::finish;
      job.bytes = 1024;
      job.run = [run, f](Store& st) { st.finish_run(run, f); };
      auto s = session_of();
      if (s) s->remote_ended(m.outcome, m.text, m.metrics);
      ack_after(std::move(job), station_id, run, m.seq, true, s);
      return "";
    }
  }
  --in_flight_[station_id];
  return "";
}

}  // namespace maglev::server
