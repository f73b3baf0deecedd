// The queue of one physical rig: one holder at a time, the others waiting first come, first
// served. A holder's slot lasts slot_s from the moment it is granted; it ends early when the
// holder leaves, when an instructor ends it, or when the holder has been idle (no session on the
// rig) for idle_s. The next in line is granted at once. Plain logic with the time passed in, so
// that it is tested without clocks; RigManager (rig_manager.h) owns one per rig and serializes
// calls.
//
// Its state is kept in the database (RigManager, migrations/0008_rig_queues.sql) so that every
// lab server of a cluster sees one queue per rig: snapshot() writes it with the times as Unix
// milliseconds, restore() reads it back on this server's clock.
#pragma once

#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdint>
#include <deque>
#include <optional>
#include <string>

namespace maglev::server {

class RigQueue {
 public:
  using clock = std::chrono::steady_clock;

  struct Entry {
    std::int64_t user_id = 0;
    std::string username;
    clock::time_point joined{};
  };
  // Why a holder lost the rig (expire() and the others report it).
  struct Release {
    std::int64_t user_id = 0;
    std::string reason;   // "slot of 600 s over", "idle for 120 s", "left", "ended by instructor"
  };

  RigQueue(double slot_s, double idle_s);

  // Joins the queue (or is granted at once when the rig is free and nobody waits). Joining
  // twice keeps the first place. Returns the position: 0 = holder, 1 = next, ...
  int join(std::int64_t user_id, const std::string& username, clock::time_point now);
  // Leaves the queue, or gives up the slot (the next is granted). Returns the release when the
  // caller was the holder.
  std::optional<Release> leave(std::int64_t user_id, clock::time_point now);
  // Ends the holder's slot (an instructor). Returns the release, if there was a holder.
  std::optional<Release> end_slot(clock::time_point now, const std::string& reason = "ended by an instructor");
  // Ends the slot of a holder whose time is over or who has been idle; call periodically.
  std::optional<Release> expire(clock::time_point now);
  // The holder has a session running on the rig (not idle) or not, from now.
  void set_active(bool active, clock::time_point now);
  // Everyone out (rig taken out of service); the holder's release says `reason`.
  void clear(clock::time_point now, const std::string& reason = "the rig was taken out of service");

  // The queue as JSON, its times as Unix ms (now_ms is `now` on the wall clock): holder,
  // granted_at_ms, idle_since_ms, active, waiting [{user_id, username, joined_at_ms}], and the
  // last release (user_id, reason), so that the server running the holder's session learns why
  // its slot ended elsewhere.
  nlohmann::json snapshot(clock::time_point now, std::int64_t now_ms) const;
  // Replaces the queue by a snapshot (slot_s and idle_s stay this queue's). Throws
  // std::invalid_argument naming the field of a snapshot it cannot read, and then changes nothing.
  void restore(const nlohmann::json& snapshot, clock::time_point now, std::int64_t now_ms);
  std::optional<Release> last_release() const { return last_release_; }

  std::optional<Entry> holder() const;
  // 0 holder, 1.. waiting, -1 not in the queue.
  int position(std::int64_t user_id) const;
  // Seconds until user_id is granted, at most (the rest of the current slot, then a whole slot
  // for each one ahead); 0 for the holder, -1 when not in the queue.
  double estimated_wait_s(std::int64_t user_id, clock::time_point now) const;
  double slot_remaining_s(clock::time_point now) const;   // 0 with no holder
  const std::deque<Entry>& waiting() const { return waiting_; }
  bool active() const { return active_; }
  double slot_s() const { return slot_s_; }
  double idle_s() const { return idle_s_; }

 private:
  void grant_next(clock::time_point now);

  double slot_s_, idle_s_;
  std::optional<Entry> holder_;
  clock::time_point granted_at_{};
  clock::time_point idle_since_{};
  bool active_ = false;
  std::deque<Entry> waiting_;
  std::optional<Release> last_release_;
};

}  // namespace maglev::server
