// The queue of one physical rig: one holder at a time, the others waiting first come, first
// served. A holder's slot lasts slot_s from the moment it is granted; it ends early when the
// holder leaves, when an instructor ends it, or when the holder has been idle (no session on the
// rig) for idle_s. The next in line is granted at once. Plain logic with the time passed in, so
// that it is tested without clocks; RigManager (rig_manager.h) owns one per rig and serializes
// calls.
#pragma once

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
  void clear(clock::time_point now);   // everyone out (rig taken out of service)

  std::optional<Entry> holder() const;
  // 0 holder, 1.. waiting, -1 not in the queue.
  int position(std::int64_t user_id) const;
  // Seconds until user_id is granted, at most (the rest of the current slot, then a whole slot
  // for each one ahead); 0 for the holder, -1 when not in the queue.
  double estimated_wait_s(std::int64_t user_id, clock::time_point now) const;
  double slot_remaining_s(clock::time_point now) const;   // 0 with no holder
  const std::deque<Entry>& waiting() const { return waiting_; }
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
};

}  // namespace maglev::server
