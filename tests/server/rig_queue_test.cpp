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
  q.clear(T0 + 8s);
  EXPECT_FALSE(q.holder());
  EXPECT_EQ(q.position(4), -1);
}
