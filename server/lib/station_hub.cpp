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

void StationHub::track(std::int64_t run_id, std::int64_t station_id, std::weak_ptr<LabSession> session) {
  std::lock_guard lock(mutex_);
  sessions_[run_id] = {station_id, std::move(session)};
  Upload& u = uploads_[run_id];
  u.station_id = station_id;
}

std::shared_ptr<LabSession> StationHub::live(std::int64_t run_id) {
  std::lock_guard lock(mutex_);
  auto it = sessions_.find(run_id);
  if (it == sessions_.end()) return nullptr;
  auto s = it->second.second.lock();
  if (!s) sessions_.erase(it);
  return s;
}

StationHub::Upload& StationHub::upload_of(std::int64_t station_id, std::int64_t run_id, std::unique_lock<std::mutex>& lock) {
  if (auto it = uploads_.find(run_id); it != uploads_.end()) return it->second;
  // First seen since this server started (it restarted, or the run was made by another): what
  // the store holds. No job of this run was queued by this process, so the store is up to date.
  if (!links_.count(station_id)) return uploads_[run_id];   // unreachable: message() checked the link
  const std::string name = links_[station_id].name;
  lock.unlock();
  Upload u;
  u.station_id = station_id;
  try {
    const auto detail = store_.get_run(run_id);
    // A station's runs are on rig@station; the lab server's own station's on a rig id alone.
    const std::string suffix = std::string(1, kStationRigSeparator) + name;
    const std::string rig = detail ? detail->summary.rig : std::string();
    const bool ours = name.empty() ? !rig.empty() && rig.find(kStationRigSeparator) == std::string::npos && rig.rfind("sim:", 0) != 0
                                   : rig.size() > suffix.size() && rig.compare(rig.size() - suffix.size(), suffix.size(), suffix) == 0;
    if (!detail || !ours || detail->summary.outcome != "running") {
      u.foreign = true;
    } else {
      u.rows = store_.trace_extent(run_id).rows;
      for (const auto& c : detail->changes) u.changes.insert(c.sample);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "maglev-lab: station upload of run %lld: %s\n", static_cast<long long>(run_id),
                 config::excerpt(e.what(), 300).c_str());
    u.foreign = true;
  }
  lock.lock();
  return uploads_.emplace(run_id, std::move(u)).first->second;
}

void StationHub::ack_after(StoreWriter::Job job, std::int64_t station_id, std::int64_t seq) {
  job.on_stored = [this, station_id, seq] { send(station_id, station_ack_text(seq)); };
  if (!job.run) job.run = [](Store&) {};
  writer_.enqueue(std::move(job));
}

std::string StationHub::message(std::int64_t station_id, std::uint64_t serial, const StationMessage& m) {
  using T = StationMessage::Type;
  std::unique_lock lock(mutex_);
  {
    auto it = links_.find(station_id);
    if (it == links_.end() || it->second.serial != serial) return "";   // a replaced link's last words
  }
  Upload& u = upload_of(station_id, m.run, lock);
  if (u.station_id != station_id) return "run " + std::to_string(m.run) + " is not this station's";
  const std::int64_t run = m.run;
  StoreWriter::Job job;
  job.run_id = run;
  if (u.foreign || u.ended) {
    // A run this station does not run (deleted since, or another's), or one whose end is stored:
    // nothing to store; acknowledged so that the station's spool lets it go.
    lock.unlock();
    if (u.foreign && m.type == T::chunk)
      send(station_id, station_stop_text(run, "the lab server has no running run " + std::to_string(run)));
    ack_after(std::move(job), station_id, m.seq);
    return "";
  }
  auto session_of = [&]() {
    lock.unlock();
    return live(run);
  };
  switch (m.type) {
    case T::rigs: break;
    case T::started: {
      auto s = session_of();
      if (!s)   // the server restarted meanwhile: nobody watches it, so it stops
        send(station_id, station_stop_text(run, "the lab server has no live session for this run (it restarted)"));
      ack_after(std::move(job), station_id, m.seq);
      return "";
    }
    case T::changed: {
      const bool fresh = u.changes.insert(m.sample).second;
      if (fresh) {
        job.kind = StoreWriter::Job::Kind::change;
        job.bytes = 256;
        RunChange rc{m.sample, unix_ms(), m.change};
        job.run = [run, rc](Store& st) { st.add_change(run, rc); };
      }
      auto s = session_of();
      if (s && fresh) s->remote_changed(m.sample, m.change, m.change_seq);
      ack_after(std::move(job), station_id, m.seq);
      return "";
    }
    case T::change_refused: {
      auto s = session_of();
      if (s) s->remote_change_refused(m.change_seq, m.text);
      ack_after(std::move(job), station_id, m.seq);
      return "";
    }
    case T::chunk: {
      const std::int64_t end = m.first + m.count;
      if (m.first > u.rows) {
        // Rows before it were never received: a station sends its spool in order, so this is a
        // station that lost them. Not acknowledged; the run's stored trace ends where it is.
        std::fprintf(stderr, "maglev-lab: station %lld sent run %lld's rows from %lld, stored up to %lld: refused\n",
                     static_cast<long long>(station_id), static_cast<long long>(run), static_cast<long long>(m.first),
                     static_cast<long long>(u.rows));
        return "";
      }
      if (end > u.rows) {
        const std::int64_t skip = u.rows - m.first;
        auto chunk = std::make_shared<TraceChunk>();
        chunk->first_sample = u.rows;
        chunk->sample_count = end - u.rows;
        const std::size_t row_bytes = static_cast<std::size_t>(m.columns) * 8;
        chunk->data.assign(m.data.begin() + static_cast<std::ptrdiff_t>(static_cast<std::size_t>(skip) * row_bytes), m.data.end());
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
      ack_after(std::move(job), station_id, m.seq);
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
      ack_after(std::move(job), station_id, m.seq);
      return "";
    }
  }
  return "";
}

}  // namespace maglev::server
