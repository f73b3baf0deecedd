// RigQueue: first come, first served slots of one physical rig (see rig_queue.h).
#include "maglev/server/rig_queue.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace maglev::server {

namespace {
std::string seconds_text(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", s);
  return buf;
}
double seconds(RigQueue::clock::duration d) { return std::chrono::duration<double>(d).count(); }
}  // namespace

RigQueue::RigQueue(double slot_s, double idle_s) : slot_s_(slot_s), idle_s_(idle_s) {}

int RigQueue::join(std::int64_t user_id, const std::string& username, clock::time_point now) {
  if (const int p = position(user_id); p >= 0) return p;
  waiting_.push_back({user_id, username, now});
  if (!holder_) grant_next(now);
  return position(user_id);
}

std::optional<RigQueue::Release> RigQueue::leave(std::int64_t user_id, clock::time_point now) {
  if (holder_ && holder_->user_id == user_id) return end_slot(now, "left");
  waiting_.erase(std::remove_if(waiting_.begin(), waiting_.end(), [&](const Entry& e) { return e.user_id == user_id; }),
                 waiting_.end());
  return std::nullopt;
}

std::optional<RigQueue::Release> RigQueue::end_slot(clock::time_point now, const std::string& reason) {
  if (!holder_) return std::nullopt;
  Release r{holder_->user_id, reason};
  holder_.reset();
  active_ = false;
  grant_next(now);
  return r;
}

std::optional<RigQueue::Release> RigQueue::expire(clock::time_point now) {
  if (!holder_) return std::nullopt;
  if (seconds(now - granted_at_) >= slot_s_) return end_slot(now, "the slot of " + seconds_text(slot_s_) + " s is over");
  if (!active_ && seconds(now - idle_since_) >= idle_s_)
    return end_slot(now, "idle for " + seconds_text(idle_s_) + " s without a session on the rig");
  return std::nullopt;
}

void RigQueue::set_active(bool active, clock::time_point now) {
  if (active_ && !active) idle_since_ = now;
  active_ = active;
}

void RigQueue::clear(clock::time_point now) {
  holder_.reset();
  waiting_.clear();
  active_ = false;
  idle_since_ = now;
}

void RigQueue::grant_next(clock::time_point now) {
  if (waiting_.empty()) return;
  holder_ = waiting_.front();
  waiting_.pop_front();
  granted_at_ = now;
  idle_since_ = now;
  active_ = false;
}

std::optional<RigQueue::Entry> RigQueue::holder() const { return holder_; }

int RigQueue::position(std::int64_t user_id) const {
  if (holder_ && holder_->user_id == user_id) return 0;
  for (size_t i = 0; i < waiting_.size(); ++i)
    if (waiting_[i].user_id == user_id) return static_cast<int>(i) + 1;
  return -1;
}

double RigQueue::slot_remaining_s(clock::time_point now) const {
  if (!holder_) return 0.0;
  return std::max(0.0, slot_s_ - seconds(now - granted_at_));
}

double RigQueue::estimated_wait_s(std::int64_t user_id, clock::time_point now) const {
  const int p = position(user_id);
  if (p <= 0) return p == 0 ? 0.0 : -1.0;
  return slot_remaining_s(now) + static_cast<double>(p - 1) * slot_s_;
}

}  // namespace maglev::server
