// The single writer: group commit, isolation of failed requests, the bounded queue —
// on both backends.
#include <gtest/gtest.h>
#include <stdlib.h>

#include <atomic>
#include <condition_variable>
#include <filesystem>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "d4gr/storage/sqlite.hpp"
#include "d4gr/storage/store.hpp"
#include "backends.hpp"

namespace d4gr::storage {
namespace {

using test::Backend;
using test::TestDatabase;

SessionRecord make_session(const std::string& id) {
  SessionRecord s;
  s.id = id;
  s.user_id = "user-" + id;
  s.domain = "blocks";
  s.policy = "d4gr";
  return s;
}

EventRecord make_event(std::int64_t seq) {
  return {seq, 1000 + seq, "sensor", "{\"seq\":" + std::to_string(seq) + "}"};
}

// Counts completions and lets a test wait for them without sleeping.
class Completions {
 public:
  void record(std::size_t index, const Status& status) {
    std::lock_guard lock(mutex_);
    if (statuses_.size() <= index) {
      statuses_.resize(index + 1);
      calls_.resize(index + 1, 0);
    }
    statuses_[index] = status;
    ++calls_[index];
    ++total_;
    cv_.notify_all();
  }
  void wait_for(std::size_t n) {
    std::unique_lock lock(mutex_);
    cv_.wait(lock, [&] { return total_ >= n; });
  }
  std::vector<int> calls() const {
    std::lock_guard lock(mutex_);
    return calls_;
  }
  std::vector<Status> statuses() const {
    std::lock_guard lock(mutex_);
    return statuses_;
  }

 private:
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::vector<Status> statuses_;
  std::vector<int> calls_;
  std::size_t total_ = 0;
};

class WriterTest : public ::testing::TestWithParam<Backend> {
 protected:
  WriterTest() : db_(GetParam()) {}
  TestDatabase db_;
};
D4GR_ON_BOTH_BACKENDS(WriterTest);

TEST_P(WriterTest, GroupCommitUnderManyConcurrentSessions) {
  StoreOptions options;
  options.queue_capacity = 100000;
  Store store = Store::open(db_.location(), options);

  constexpr int threads = 8;
  constexpr int requests_per_thread = 150;
  constexpr int total = threads * requests_per_thread;
  for (int t = 0; t < threads; ++t) ASSERT_TRUE(store.create_session(make_session("s" + std::to_string(t))).ok());

  Completions completions;
  std::atomic<int> refused{0};
  std::vector<std::thread> workers;
  for (int t = 0; t < threads; ++t) {
    workers.emplace_back([&, t] {
      const std::string id = "s" + std::to_string(t);
      std::int64_t seq = 0;
      for (int r = 0; r < requests_per_thread; ++r) {
        // Alternate one- and two-event requests.
        std::vector<EventRecord> events{make_event(++seq)};
        if (r % 2 == 1) events.push_back(make_event(++seq));
        const std::size_t index = static_cast<std::size_t>(t * requests_per_thread + r);
        const Status accepted = store.append(
            {id, std::move(events), {}},
            [&completions, index](const Status& status) { completions.record(index, status); });
        if (!accepted.ok()) ++refused;
      }
    });
  }
  for (auto& w : workers) w.join();
  ASSERT_EQ(refused.load(), 0);
  completions.wait_for(total);

  const auto calls = completions.calls();
  ASSERT_EQ(calls.size(), static_cast<std::size_t>(total));
  for (int i = 0; i < total; ++i) EXPECT_EQ(calls[static_cast<std::size_t>(i)], 1) << "request " << i;
  for (const Status& s : completions.statuses()) EXPECT_TRUE(s.ok()) << s;

  const std::int64_t events_per_session = requests_per_thread + requests_per_thread / 2;
  for (int t = 0; t < threads; ++t) {
    const std::string id = "s" + std::to_string(t);
    const auto events = store.all_events(id);
    ASSERT_EQ(static_cast<std::int64_t>(events.size()), events_per_session) << id;
    for (std::size_t i = 0; i < events.size(); ++i) {
      EXPECT_EQ(events[i], make_event(static_cast<std::int64_t>(i) + 1)) << id;
    }
    EXPECT_EQ(store.get_session(id)->last_seq, events_per_session);
  }

  const WriterStats stats = store.writer_stats();
  EXPECT_EQ(stats.requests_committed, static_cast<std::uint64_t>(total));
  EXPECT_EQ(stats.requests_failed, 0U);
  EXPECT_EQ(stats.events_committed, static_cast<std::uint64_t>(events_per_session * threads));
  EXPECT_LT(stats.transactions, static_cast<std::uint64_t>(total)) << "no grouping happened";
  EXPECT_GT(stats.transactions, 0U);
}

TEST_P(WriterTest, AFailedRequestDoesNotPoisonItsGroup) {
  const std::string path = db_.location();
  StoreOptions options;
  options.busy_timeout = std::chrono::milliseconds(60000);
  Store store = Store::open(path, options);
  for (const char* id : {"plug", "a", "b", "c"}) ASSERT_TRUE(store.create_session(make_session(id)).ok());

  auto lock = db_.block_writes();
  Completions completions;
  auto append = [&](std::size_t index, std::string id, std::int64_t seq) {
    return store.append({std::move(id), {make_event(seq)}, {}},
                        [&completions, index](const Status& s) { completions.record(index, s); });
  };
  // The writer may take the plug alone and then block; everything after it is queued
  // behind the lock and lands in one group.
  ASSERT_TRUE(append(0, "plug", 1).ok());
  ASSERT_TRUE(append(1, "a", 1).ok());
  ASSERT_TRUE(append(2, "b", 5).ok());      // wrong seq
  ASSERT_TRUE(append(3, "ghost", 1).ok());  // unknown session
  ASSERT_TRUE(append(4, "c", 1).ok());
  ASSERT_TRUE(append(5, "a", 2).ok());
  ASSERT_TRUE(append(6, "a", 2).ok());  // duplicate seq
  lock->release();
  completions.wait_for(7);

  const auto statuses = completions.statuses();
  EXPECT_TRUE(statuses[0].ok()) << statuses[0];
  EXPECT_TRUE(statuses[1].ok()) << statuses[1];
  EXPECT_EQ(statuses[2], errc::bad_sequence) << statuses[2];
  EXPECT_EQ(statuses[3], errc::not_found) << statuses[3];
  EXPECT_TRUE(statuses[4].ok()) << statuses[4];
  EXPECT_TRUE(statuses[5].ok()) << statuses[5];
  EXPECT_EQ(statuses[6], errc::bad_sequence) << statuses[6];

  EXPECT_EQ(store.all_events("a").size(), 2U);
  EXPECT_TRUE(store.all_events("b").empty());
  EXPECT_EQ(store.all_events("c").size(), 1U);
  const WriterStats stats = store.writer_stats();
  EXPECT_LE(stats.transactions, 2U);  // the plug, then one group for the rest
  EXPECT_EQ(stats.requests_committed, 4U);
  EXPECT_EQ(stats.requests_failed, 3U);
}

TEST_P(WriterTest, ARequestFailingHalfwayIsRolledBackAlone) {
  const std::string path = db_.location();
  StoreOptions options;
  options.busy_timeout = std::chrono::milliseconds(60000);
  Store store = Store::open(path, options);
  for (const char* id : {"a", "b"}) ASSERT_TRUE(store.create_session(make_session(id)).ok());
  {
    // Only a failure at INSERT time (after earlier rows of the request were written)
    // needs the savepoint; provoke one with a test-only trigger.
    db_.exec("d4gr",
             "CREATE TRIGGER test_boom BEFORE INSERT ON events WHEN NEW.payload = 'boom' "
             "BEGIN SELECT RAISE(ABORT, 'boom'); END",
             "CREATE FUNCTION test_boom() RETURNS trigger LANGUAGE plpgsql AS $$ BEGIN "
             "IF NEW.payload = 'boom' THEN RAISE EXCEPTION 'boom'; END IF; RETURN NEW; END $$; "
             "CREATE TRIGGER test_boom BEFORE INSERT ON events FOR EACH ROW EXECUTE FUNCTION test_boom()");
  }
  auto lock = db_.block_writes();
  Completions completions;
  std::vector<EventRecord> halfway{make_event(1), make_event(2), make_event(3)};
  halfway[2].payload = "boom";
  ASSERT_TRUE(store.append({"b", {make_event(1)}, {}},
                           [&](const Status& s) { completions.record(0, s); }).ok());
  ASSERT_TRUE(store.append({"a", halfway, {}}, [&](const Status& s) { completions.record(1, s); }).ok());
  ASSERT_TRUE(store.append({"b", {make_event(2)}, {}},
                           [&](const Status& s) { completions.record(2, s); }).ok());
  lock->release();
  completions.wait_for(3);
  const auto statuses = completions.statuses();
  EXPECT_TRUE(statuses[0].ok()) << statuses[0];
  EXPECT_FALSE(statuses[1].ok());
  EXPECT_NE(statuses[1].message().find("boom"), std::string::npos) << statuses[1];
  EXPECT_TRUE(statuses[2].ok()) << statuses[2];
  EXPECT_TRUE(store.all_events("a").empty());  // events 1 and 2 were undone too
  EXPECT_EQ(store.get_session("a")->last_seq, 0);
  EXPECT_EQ(store.all_events("b").size(), 2U);
  EXPECT_TRUE(store.append_sync({"a", {make_event(1)}, {}}).ok());
}

TEST_P(WriterTest, FullQueueReturnsBusyWithoutBlocking) {
  const std::string path = db_.location();
  StoreOptions options;
  options.busy_timeout = std::chrono::milliseconds(60000);
  options.queue_capacity = 4;
  options.max_batch = 4;
  Store store = Store::open(path, options);
  constexpr std::size_t attempts = 4 + 4 + 2;  // > capacity + one group in flight
  for (std::size_t i = 0; i < attempts; ++i) {
    ASSERT_TRUE(store.create_session(make_session("s" + std::to_string(i))).ok());
  }

  // The writer can take at most one group (max_batch) before it blocks on the lock, and
  // the queue holds at most queue_capacity more: some of `attempts` must be refused.
  auto lock = db_.block_writes();
  Completions completions;
  std::vector<std::size_t> accepted;
  std::vector<Status> refusals;
  for (std::size_t i = 0; i < attempts; ++i) {
    const Status status = store.append({"s" + std::to_string(i), {make_event(1)}, {}},
                                       [&completions, i](const Status& s) { completions.record(i, s); });
    if (status.ok()) {
      accepted.push_back(i);
    } else {
      refusals.push_back(status);
    }
  }
  ASSERT_FALSE(refusals.empty());
  for (const Status& s : refusals) EXPECT_EQ(s, errc::busy) << s;
  EXPECT_EQ(store.writer_stats().rejected_busy, refusals.size());
  EXPECT_LE(accepted.size(), options.queue_capacity + options.max_batch);

  lock->release();
  completions.wait_for(accepted.size());
  const auto statuses = completions.statuses();
  for (std::size_t i : accepted) EXPECT_TRUE(statuses[i].ok()) << statuses[i];
  EXPECT_EQ(store.writer_stats().requests_committed, accepted.size());
}

TEST_P(WriterTest, StopDrainsEverythingAccepted) {
  Store store = Store::open(db_.location());
  ASSERT_TRUE(store.create_session(make_session("s")).ok());
  std::atomic<int> ok{0};
  constexpr int n = 200;
  for (int i = 1; i <= n; ++i) {
    ASSERT_TRUE(store.append({"s", {make_event(i)}, {}}, [&ok](const Status& s) {
                       if (s.ok()) ++ok;
                     }).ok());
  }
  store.stop();
  EXPECT_EQ(ok.load(), n);  // every callback ran before stop() returned
  EXPECT_EQ(store.all_events("s").size(), static_cast<std::size_t>(n));  // reads still work
  EXPECT_EQ(store.append({"s", {make_event(n + 1)}, {}}, [](const Status&) {}), errc::stopped);
  EXPECT_EQ(store.append_sync({"s", {make_event(n + 1)}, {}}), errc::stopped);
  store.stop();  // idempotent
}

TEST_P(WriterTest, CallbackExceptionsDoNotKillTheWriter) {
  Store store = Store::open(db_.location());
  ASSERT_TRUE(store.create_session(make_session("s")).ok());
  ASSERT_TRUE(store.append({"s", {make_event(1)}, {}},
                           [](const Status&) { throw std::runtime_error("handler bug"); }).ok());
  EXPECT_TRUE(store.append_sync({"s", {make_event(2)}, {}}).ok());
  EXPECT_EQ(store.all_events("s").size(), 2U);
}

TEST_P(WriterTest, AppendSyncFromACallbackIsRefused) {
  Store store = Store::open(db_.location());
  ASSERT_TRUE(store.create_session(make_session("s")).ok());
  Completions completions;
  ASSERT_TRUE(store.append({"s", {make_event(1)}, {}}, [&](const Status&) {
                     completions.record(0, store.append_sync({"s", {make_event(2)}, {}}));
                   }).ok());
  completions.wait_for(1);
  EXPECT_EQ(completions.statuses()[0], errc::invalid_argument);
}

TEST_P(WriterTest, CommitLatencyHistogramIsConsistent) {
  Store store = Store::open(db_.location());
  ASSERT_TRUE(store.create_session(make_session("s")).ok());
  for (int i = 1; i <= 20; ++i) ASSERT_TRUE(store.append_sync({"s", {make_event(i)}, {}}).ok());
  const WriterStats stats = store.writer_stats();
  const LatencyHistogram& h = stats.commit_latency;
  EXPECT_EQ(stats.transactions, 20U);  // append_sync one at a time: one transaction each
  EXPECT_EQ(h.count, stats.transactions);
  EXPECT_EQ(h.cumulative.back(), h.count);
  for (std::size_t i = 1; i < h.cumulative.size(); ++i) EXPECT_LE(h.cumulative[i - 1], h.cumulative[i]);
  EXPECT_GT(h.sum_ms, 0.0);
  EXPECT_EQ(stats.queue_depth, 0U);
  EXPECT_EQ(stats.queue_capacity, StoreOptions{}.queue_capacity);
}

}  // namespace
}  // namespace d4gr::storage
