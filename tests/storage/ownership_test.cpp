// Replicas and session ownership (schema version 3), on both backends: leases on the
// database's clock, claims, takeover after a lease runs out, and the append fence that
// keeps a replica that lost a session from ever writing to it again.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "backends.hpp"
#include "d4gr/storage/store.hpp"

namespace d4gr::storage {
namespace {

using namespace std::chrono_literals;
using test::Backend;
using test::TestDatabase;

SessionRecord owned_session(const std::string& id, std::optional<std::string> owner) {
  SessionRecord s;
  s.id = id;
  s.user_id = "alice";
  s.domain = "kitchen";
  s.policy = "d4gr";
  s.seed = 7;
  s.created_at_ms = 1000;
  s.owner_id = std::move(owner);
  return s;
}

AppendRequest fenced(const std::string& session, std::int64_t seq, std::optional<std::string> owner) {
  AppendRequest r;
  r.session_id = session;
  r.events.push_back({seq, 2000 + seq, "sensor", "{}"});
  r.owner_id = std::move(owner);
  return r;
}

class OwnershipTest : public ::testing::TestWithParam<Backend> {
 protected:
  OwnershipTest() : db_(GetParam()), path_(db_.location()), store_(Store::open(path_)) {}

  // Polls until the replica's lease has run out on the database's clock.
  bool wait_until_expired(const std::string& id, std::chrono::milliseconds deadline = 5s) {
    const auto until = std::chrono::steady_clock::now() + deadline;
    while (std::chrono::steady_clock::now() < until) {
      for (const auto& r : store_.replicas())
        if (r.id == id && !r.live) return true;
      std::this_thread::sleep_for(20ms);
    }
    return false;
  }

  TestDatabase db_;
  std::string path_;
  Store store_;
};
D4GR_ON_BOTH_BACKENDS(OwnershipTest);

TEST_P(OwnershipTest, ALiveOwnerKeepsItsSessionAndOnlyItCanAppend) {
  ASSERT_TRUE(store_.register_replica("a", "http://127.0.0.1:1001", "ia", 60s, 1).ok());
  ASSERT_TRUE(store_.register_replica("b", "http://127.0.0.1:1002", "ib", 60s, 1).ok());
  ASSERT_TRUE(store_.create_session(owned_session("s1", "a")).ok());

  auto owner = store_.session_owner("s1");
  ASSERT_TRUE(owner);
  EXPECT_EQ(owner->owner_id, "a");
  EXPECT_EQ(owner->owner_address, "http://127.0.0.1:1001");
  EXPECT_TRUE(owner->owner_live);
  EXPECT_EQ(store_.get_session("s1")->owner_id, "a");

  EXPECT_EQ(store_.claim_session("s1", "b"), errc::not_owner);
  EXPECT_EQ(store_.append_sync(fenced("s1", 1, "b")), errc::not_owner);
  EXPECT_TRUE(store_.append_sync(fenced("s1", 1, "a")).ok());
  EXPECT_TRUE(store_.claim_session("s1", "a").ok());  // claiming one's own is ok
  EXPECT_EQ(store_.all_events("s1").size(), 1u);
  EXPECT_EQ(store_.owned_sessions("a"), std::vector<std::string>{"s1"});
  EXPECT_TRUE(store_.owned_sessions("b").empty());
  EXPECT_FALSE(store_.session_owner("nope"));
  EXPECT_EQ(store_.claim_session("nope", "b"), errc::not_found);
}

TEST_P(OwnershipTest, AnExpiredLeaseIsTakenOverAndTheOldOwnerIsFenced) {
  ASSERT_TRUE(store_.register_replica("a", "http://a", "ia", 150ms, 1).ok());
  ASSERT_TRUE(store_.register_replica("b", "http://b", "ib", 60s, 1).ok());
  ASSERT_TRUE(store_.create_session(owned_session("s1", "a")).ok());
  ASSERT_TRUE(store_.append_sync(fenced("s1", 1, "a")).ok());
  EXPECT_EQ(store_.claim_session("s1", "b"), errc::not_owner);  // a is still live

  ASSERT_TRUE(wait_until_expired("a"));
  EXPECT_FALSE(store_.session_owner("s1")->owner_live);
  ASSERT_TRUE(store_.claim_session("s1", "b").ok());
  EXPECT_EQ(store_.session_owner("s1")->owner_id, "b");

  // a comes back (its heartbeat works again): it renews, but the session stays b's.
  EXPECT_TRUE(store_.renew_replica("a", "ia", 60s).ok());
  EXPECT_EQ(store_.append_sync(fenced("s1", 2, "a")), errc::not_owner);
  EXPECT_EQ(store_.claim_session("s1", "a"), errc::not_owner);
  EXPECT_TRUE(store_.append_sync(fenced("s1", 2, "b")).ok());
  EXPECT_EQ(store_.all_events("s1").size(), 2u);
  EXPECT_TRUE(store_.owned_sessions("a").empty());
}

TEST_P(OwnershipTest, ARestartWithTheSameIdTakesTheIdOverAndTheOldProcessLosesIt) {
  ASSERT_TRUE(store_.register_replica("a", "http://a", "first", 60s, 1).ok());
  ASSERT_TRUE(store_.register_replica("a", "http://a2", "second", 60s, 2).ok());
  EXPECT_EQ(store_.renew_replica("a", "first", 60s), errc::not_owner);
  EXPECT_TRUE(store_.renew_replica("a", "second", 60s).ok());
  EXPECT_EQ(store_.renew_replica("ghost", "x", 60s), errc::not_found);
  EXPECT_EQ(store_.retire_replica("a", "first"), errc::not_owner);
  const auto all = store_.replicas();
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].address, "http://a2");
  EXPECT_EQ(all[0].instance, "second");
  EXPECT_TRUE(all[0].live);
  EXPECT_EQ(store_.register_replica("", "x", "i", 1s, 0), errc::invalid_argument);
  EXPECT_EQ(store_.register_replica("a", "x", "i", 0ms, 0), errc::invalid_argument);
}

TEST_P(OwnershipTest, RetiringReleasesTheSessionsForAnImmediateClaim) {
  ASSERT_TRUE(store_.register_replica("a", "http://a", "ia", 60s, 1).ok());
  ASSERT_TRUE(store_.create_session(owned_session("s1", "a")).ok());
  ASSERT_TRUE(store_.create_session(owned_session("s2", "a")).ok());
  ASSERT_TRUE(store_.retire_replica("a", "ia").ok());
  EXPECT_FALSE(store_.session_owner("s1")->owner_id);
  EXPECT_FALSE(store_.replicas()[0].live);
  EXPECT_TRUE(store_.claim_session("s1", "b").ok());
  EXPECT_EQ(store_.session_owner("s1")->owner_id, "b");
  EXPECT_FALSE(store_.session_owner("s2")->owner_id);
}

TEST_P(OwnershipTest, EndedSessionsCannotBeClaimedAndUnownedOnesCan) {
  ASSERT_TRUE(store_.create_session(owned_session("old", std::nullopt)).ok());  // before v3
  EXPECT_TRUE(store_.claim_session("old", "b").ok());
  ASSERT_TRUE(store_.end_session("old", 5000).ok());
  EXPECT_EQ(store_.claim_session("old", "c"), errc::session_ended);
  EXPECT_TRUE(store_.owned_sessions("b").empty());  // open sessions only
  // An unfenced append (a tool, the single-process path) is not checked.
  ASSERT_TRUE(store_.create_session(owned_session("s3", "a")).ok());
  EXPECT_TRUE(store_.append_sync(fenced("s3", 1, std::nullopt)).ok());
}

TEST_P(OwnershipTest, OfTwoLiveReplicasRacingForAnOrphanExactlyOneWins) {
  Store other = Store::open(path_);
  ASSERT_TRUE(store_.register_replica("a", "http://a", "ia", 60s, 1).ok());
  ASSERT_TRUE(other.register_replica("b", "http://b", "ib", 60s, 1).ok());
  constexpr int sessions = 30;
  for (int i = 0; i < sessions; ++i)
    ASSERT_TRUE(store_.create_session(owned_session("s" + std::to_string(i), std::nullopt)).ok());
  std::vector<int> won_a(sessions), won_b(sessions);
  std::thread a([&] {
    for (int i = 0; i < sessions; ++i) won_a[i] = store_.claim_session("s" + std::to_string(i), "a").ok();
  });
  std::thread b([&] {
    for (int i = 0; i < sessions; ++i) won_b[i] = other.claim_session("s" + std::to_string(i), "b").ok();
  });
  a.join();
  b.join();
  for (int i = 0; i < sessions; ++i) {
    EXPECT_EQ(won_a[i] + won_b[i], 1) << "session s" << i;
    EXPECT_EQ(store_.session_owner("s" + std::to_string(i))->owner_id, won_a[i] ? "a" : "b");
  }
}

}  // namespace
}  // namespace d4gr::storage
