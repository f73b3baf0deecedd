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
  last_release_ = r;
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

void RigQueue::clear(clock::time_point now, const std::string& reason) {
  if (holder_) last_release_ = Release{holder_->user_id, reason};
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

namespace {
using nlohmann::json;
using ms = std::chrono::milliseconds;

std::int64_t wall_ms(RigQueue::clock::time_point t, RigQueue::clock::time_point now, std::int64_t now_ms) {
  return now_ms - std::chrono::duration_cast<ms>(now - t).count();
}
RigQueue::clock::time_point steady(std::int64_t t_ms, RigQueue::clock::time_point now, std::int64_t now_ms) {
  return now - ms(now_ms - t_ms);
}
json entry_json(const RigQueue::Entry& e, RigQueue::clock::time_point now, std::int64_t now_ms) {
  return {{"user_id", e.user_id}, {"username", e.username}, {"joined_at_ms", wall_ms(e.joined, now, now_ms)}};
}
const json& field(const json& j, const char* key, json::value_t type, const std::string& where) {
  if (!j.is_object() || !j.contains(key)) throw std::invalid_argument(where + "." + key + ": missing");
  const json& v = j[key];
  const bool ok = type == json::value_t::number_integer ? v.is_number_integer()
                  : type == json::value_t::boolean      ? v.is_boolean()
                  : type == json::value_t::string       ? v.is_string()
                                                        : v.type() == type;
  if (!ok) throw std::invalid_argument(where + "." + key + ": of the wrong type");
  return v;
}
RigQueue::Entry read_entry(const json& j, RigQueue::clock::time_point now, std::int64_t now_ms, const std::string& where) {
  RigQueue::Entry e;
  e.user_id = field(j, "user_id", json::value_t::number_integer, where).get<std::int64_t>();
  e.username = field(j, "username", json::value_t::string, where).get<std::string>();
  e.joined = steady(field(j, "joined_at_ms", json::value_t::number_integer, where).get<std::int64_t>(), now, now_ms);
  return e;
}
}  // namespace

json RigQueue::snapshot(clock::time_point now, std::int64_t now_ms) const {
  json waiting = json::array();
  for (const auto& e : waiting_) waiting.push_back(entry_json(e, now, now_ms));
  json j = {{"holder", holder_ ? entry_json(*holder_, now, now_ms) : json(nullptr)},
            {"granted_at_ms", wall_ms(granted_at_, now, now_ms)},
            {"idle_since_ms", wall_ms(idle_since_, now, now_ms)},
            {"active", active_},
            {"waiting", std::move(waiting)},
            {"last_release", last_release_ ? json{{"user_id", last_release_->user_id}, {"reason", last_release_->reason}}
                                           : json(nullptr)}};
  return j;
}

void RigQueue::restore(const json& j, clock::time_point now, std::int64_t now_ms) {
  if (!j.is_object()) throw std::invalid_argument("the rig queue's state is not a JSON object");
  std::optional<Entry> holder;
  if (j.contains("holder") && !j["holder"].is_null()) holder = read_entry(j["holder"], now, now_ms, "holder");
  const auto granted = steady(field(j, "granted_at_ms", json::value_t::number_integer, "queue").get<std::int64_t>(), now, now_ms);
  const auto idle = steady(field(j, "idle_since_ms", json::value_t::number_integer, "queue").get<std::int64_t>(), now, now_ms);
  const bool active = field(j, "active", json::value_t::boolean, "queue").get<bool>();
  const json& w = field(j, "waiting", json::value_t::array, "queue");
  if (w.size() > 100000) throw std::invalid_argument("queue.waiting: more than 100000 entries");
  std::deque<Entry> waiting;
  for (std::size_t i = 0; i < w.size(); ++i) waiting.push_back(read_entry(w[i], now, now_ms, "waiting[" + std::to_string(i) + "]"));
  std::optional<Release> released;
  if (j.contains("last_release") && !j["last_release"].is_null()) {
    const json& r = j["last_release"];
    released = Release{field(r, "user_id", json::value_t::number_integer, "last_release").get<std::int64_t>(),
                       field(r, "reason", json::value_t::string, "last_release").get<std::string>()};
  }
  holder_ = std::move(holder);
  granted_at_ = granted;
  idle_since_ = idle;
  active_ = active;
  waiting_ = std::move(waiting);
  last_release_ = std::move(released);
}

}  // namespace maglev::server
