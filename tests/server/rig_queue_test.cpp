// RigQueue: order, slots, idle release, instructor actions — with the time passed in.
#include "maglev/server/rig_queue.h"

#include <gtest/gtest.h>

using maglev::server::RigQueue;
using namespace std::chrono_literals;

namespace {
const RigQueue::clock::time_point T0{};
}

TEST(RigQueue, ThreeUsersGetTheRigInOrderEachForAtMostTheirSlot) {
  RigQueue q(600.0, 1e9);
  EXPECT_EQ(q.join(1, "ana", T0), 0);
  EXPECT_EQ(q.join(2, "ben", T0 + 1s), 1);
  EXPECT_EQ(q.join(3, "cai", T0 + 2s), 2);
  EXPECT_EQ(q.join(2, "ben", T0 + 3s), 1) << "joining twice keeps the first place";
  EXPECT_DOUBLE_EQ(q.estimated_wait_s(2, T0 + 100s), 500.0);
  EXPECT_DOUBLE_EQ(q.estimated_wait_s(3, T0 + 100s), 1100.0);
  EXPECT_EQ(q.estimated_wait_s(9, T0), -1.0);

  std::vector<std::int64_t> order;
  std::vector<double> held_s;
  auto t = T0;
  auto granted = T0;
  order.push_back(q.holder()->user_id);
  for (int i = 0; i < 3 * 601; ++i) {
    t += 1s;
    q.set_active(true, t);   // always busy: only the slot's end takes the rig away
    if (auto r = q.expire(t)) {
      held_s.push_back(std::chrono::duration<double>(t - granted).count());
      EXPECT_NE(r->reason.find("600 s is over"), std::string::npos) << r->reason;
      granted = t;
      if (q.holder()) order.push_back(q.holder()->user_id);
    }
  }
  EXPECT_EQ(order, (std::vector<std::int64_t>{1, 2, 3}));
  ASSERT_EQ(held_s.size(), 3u);
  for (double h : held_s) EXPECT_LE(h, 600.0);
  EXPECT_FALSE(q.holder());
}

TEST(RigQueue, LeavingAndIdleReleaseEarly) {
  RigQueue q(600.0, 60.0);
  q.join(1, "ana", T0);
  q.join(2, "ben", T0);
  q.join(3, "cai", T0);
  q.leave(2, T0 + 1s);   // a waiting user leaves: the others move up
  EXPECT_EQ(q.position(3), 1);
  EXPECT_EQ(q.position(2), -1);
  EXPECT_FALSE(q.expire(T0 + 59s));
  auto r = q.expire(T0 + 60s);   // ana never started a session
  ASSERT_TRUE(r);
  EXPECT_EQ(r->user_id, 1);
  EXPECT_NE(r->reason.find("idle for 60 s"), std::string::npos) << r->reason;
  EXPECT_EQ(q.holder()->user_id, 3);
  // cai runs for 100 s (not idle), then stops: idle counts from the end of the session
  q.set_active(true, T0 + 61s);
  EXPECT_FALSE(q.expire(T0 + 161s));
  q.set_active(false, T0 + 161s);
  EXPECT_FALSE(q.expire(T0 + 220s));
  EXPECT_TRUE(q.expire(T0 + 221s));
  EXPECT_FALSE(q.holder());
}

TEST(RigQueue, InstructorEndsTheSlotOrEmptiesTheQueue) {
  RigQueue q(600.0, 600.0);
  q.join(1, "ana", T0);
  q.join(2, "ben", T0);
  auto r = q.end_slot(T0 + 5s);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->user_id, 1);
  EXPECT_EQ(r->reason, "ended by an instructor");
  EXPECT_EQ(q.holder()->user_id, 2);
  EXPECT_DOUBLE_EQ(q.slot_remaining_s(T0 + 5s), 600.0) << "ben's slot starts when he is granted";
  auto gone = q.leave(2, T0 + 6s);
  ASSERT_TRUE(gone);
  EXPECT_EQ(gone->reason, "left");
  q.join(3, "cai", T0 + 7s);
  q.join(4, "dan", T0 + 7s);
  q.clear(T0 + 8s, "rig taken out of service by ida");
  EXPECT_FALSE(q.holder());
  EXPECT_EQ(q.position(4), -1);
  // the server running cai's session elsewhere learns why it ended, not an older release's why
  ASSERT_TRUE(q.last_release());
  EXPECT_EQ(q.last_release()->user_id, 3);
  EXPECT_EQ(q.last_release()->reason, "rig taken out of service by ida");
}

// The state every server of a cluster shares (RigQueue::snapshot, rig_manager.h): written on one
// server's clock and read on another's (another steady clock, the same wall clock), the queue is
// the same queue: order, holder, what is left of the slot, idleness, and when the slot runs out.
TEST(RigQueue, ASnapshotReadOnAnotherClockIsTheSameQueue) {
  RigQueue a(600.0, 60.0);
  a.join(1, "ana", T0 + 10s);
  a.join(2, "ben", T0 + 11s);
  a.join(3, "cai", T0 + 12s);
  a.set_active(true, T0 + 20s);
  a.set_active(false, T0 + 30s);   // idle from 30 s
  const std::int64_t wall_at_100s = 1'800'000'000'000;
  const nlohmann::json snap = a.snapshot(T0 + 100s, wall_at_100s);
  EXPECT_EQ(snap["holder"]["username"], "ana");
  EXPECT_EQ(snap["granted_at_ms"], wall_at_100s - 90'000);
  EXPECT_EQ(snap["idle_since_ms"], wall_at_100s - 70'000);
  EXPECT_EQ(snap["waiting"].size(), 2u);

  // Another server, whose steady clock reads 5000 s at that wall time, 2 s later.
  const auto T1 = T0 + 5000s;
  RigQueue b(600.0, 60.0);
  b.restore(snap, T1 + 2s, wall_at_100s + 2000);
  EXPECT_EQ(b.holder()->user_id, 1);
  EXPECT_EQ(b.position(2), 1);
  EXPECT_EQ(b.position(3), 2);
  EXPECT_DOUBLE_EQ(b.slot_remaining_s(T1 + 2s), a.slot_remaining_s(T0 + 102s));
  EXPECT_EQ(b.snapshot(T1 + 2s, wall_at_100s + 2000), snap) << "read back unchanged, it is written unchanged";
  // Idle since 30 s on a's clock: the slot is released at 90 s, i.e. already at b's first look.
  EXPECT_FALSE(a.expire(T0 + 89s));
  const auto released = b.expire(T1 + 2s);
  ASSERT_TRUE(released);
  EXPECT_EQ(released->user_id, 1);
  EXPECT_EQ(b.holder()->user_id, 2);
  EXPECT_EQ(b.last_release()->reason, released->reason);
  // ... and the reason reaches a third server that reads b's state.
  RigQueue c(600.0, 60.0);
  c.restore(b.snapshot(T1 + 3s, wall_at_100s + 3000), T0, wall_at_100s + 3000);
  ASSERT_TRUE(c.last_release());
  EXPECT_EQ(c.last_release()->user_id, 1);
  EXPECT_EQ(c.holder()->user_id, 2);
}

TEST(RigQueue, ASnapshotItCannotReadChangesNothingAndSaysWhichField) {
  RigQueue q(600.0, 60.0);
  q.join(7, "eve", T0);
  auto snap = q.snapshot(T0, 1000);
  for (const char* field : {"granted_at_ms", "waiting", "active"}) {
    auto bad = snap;
    bad[field] = "not this";
    try {
      RigQueue other(600.0, 60.0);
      other.join(9, "zed", T0);
      other.restore(bad, T0, 1000);
      ADD_FAILURE() << field << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  }
  auto bad = snap;
  bad["waiting"] = nlohmann::json::array({{{"user_id", 3}, {"username", "x"}}});
  RigQueue other(600.0, 60.0);
  other.join(9, "zed", T0);
  EXPECT_THROW(other.restore(bad, T0, 1000), std::invalid_argument);
  EXPECT_EQ(other.holder()->user_id, 9) << "a refused snapshot leaves the queue as it was";
}
