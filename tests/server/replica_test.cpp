// Replicas: two real d4gr-server processes on one PostgreSQL started by the test. A
// session created and driven on replica A is readable through B while A lives (B answers
// 307 to A, or serves what the database holds); after kill -9 of A, B takes it over by
// replaying the log within 10 s, with the identical belief and every acknowledged event,
// and accepts new ones; a WebSocket client resuming on B with after=SEQ loses nothing.
#include <gtest/gtest.h>

#include <chrono>
#include <set>
#include <string>
#include <thread>

#include "d4gr/api/domain_json.hpp"
#include "d4gr/domain.hpp"
#include "harness.hpp"
#include "postgres_server.hpp"

namespace d4gr::test {
namespace {

using namespace std::chrono_literals;

std::shared_ptr<const Domain> kitchen() {
  static auto d = [] {
    auto r = api::load_domain_file(D4GR_SOURCE_DIR "/domains/kitchen.json");
    return std::get<std::shared_ptr<const Domain>>(r);
  }();
  return d;
}

// The readings of step `s`'s effects (a perfect sensor).
json readings_of(std::size_t s) {
  const Domain& d = *kitchen();
  json j = json::object();
  for (const auto& e : d.steps[s].effect) {
    const auto& a = d.attributes[static_cast<std::size_t>(e.attribute)];
    j[a.id] = a.values[static_cast<std::size_t>(e.value)];
  }
  return j;
}

class ReplicaTest : public ::testing::Test {
 protected:
  static inline storage::test::PostgresServer* pg = nullptr;

  static void SetUpTestSuite() {
    pg = new storage::test::PostgresServer();
    ASSERT_TRUE(pg->start()) << pg->error();
  }
  static void TearDownTestSuite() {
    delete pg;
    pg = nullptr;
  }

  void SetUp() override {
    url_ = pg->url(pg->fresh_schema("replicas"));
    a_.set_db(url_);
    b_.set_db(url_);
    admin_ = a_.create_token("admin");
    alice_ = a_.create_token("device", {"alice"});
    ASSERT_FALSE(alice_.empty());
  }

  bool start(server_process& s, const std::string& id) {
    return s.start({"--replica-id", id, "--lease-ms", "2000", "--events-per-second", "1000", "--events-burst", "1000"});
  }

  std::string create_on(server_process& s) {
    http_client c(s.port());
    auto r = c.post("/v1/sessions", {{"domain", "kitchen"}, {"policy", "d4gr"}, {"seed", 11}}, alice_);
    EXPECT_EQ(r.status, 201) << r.body;
    return r.json_body().value("id", "");
  }

  std::int64_t last_seq_on(server_process& s, const std::string& id) {
    http_client c(s.port());
    return c.get("/v1/sessions/" + id, admin_).json_body().value("last_seq", std::int64_t{-1});
  }

  std::string url_, admin_, alice_;
  server_process a_, b_;
};

TEST_F(ReplicaTest, AnySessionReadsThroughEitherReplicaAndSurvivesAKillOfItsOwner) {
  ASSERT_TRUE(start(a_, "a")) << a_.log();
  ASSERT_TRUE(start(b_, "b")) << b_.log();
  const std::string id = create_on(a_);
  ASSERT_FALSE(id.empty());
  const std::string base = "/v1/sessions/" + id;

  // Drive it on A: the first steps of making tea (every kitchen step's effects).
  http_client on_a(a_.port());
  for (std::size_t s = 0; s < 6; ++s) {
    auto r = on_a.post(base + "/events", {{"readings", readings_of(s)}}, alice_);
    ASSERT_EQ(r.status, 200) << r.body;
  }
  const auto acknowledged = last_seq_on(a_, id);
  ASSERT_GT(acknowledged, 6);

  // Through B while A lives: what the database holds is served by B itself ...
  http_client on_b(b_.port());
  auto rec = on_b.get(base, admin_);
  ASSERT_EQ(rec.status, 200) << rec.body;
  EXPECT_EQ(rec.json_body().value("last_seq", std::int64_t{-1}), acknowledged);
  auto list = on_b.get("/v1/sessions", admin_);
  ASSERT_EQ(list.status, 200);
  bool listed = false;
  const json listing = list.json_body();
  for (const auto& s : listing["sessions"]) listed = listed || s.value("id", "") == id;
  EXPECT_TRUE(listed) << "B's list covers the sessions A owns: " << list.body;
  // ... and what needs the live engine is a redirect to the owner, which answers it.
  auto moved = on_b.get(base + "/belief", alice_);
  ASSERT_EQ(moved.status, 307) << moved.body;
  EXPECT_EQ(moved.header("x-d4gr-owner"), "a");
  const std::string a_url = "http://127.0.0.1:" + std::to_string(a_.port());
  EXPECT_EQ(moved.header("location"), a_url + base + "/belief");
  auto sent = on_b.post(base + "/events", {{"readings", readings_of(6)}}, alice_);
  ASSERT_EQ(sent.status, 307) << "B never appends to A's session";
  EXPECT_EQ(last_seq_on(b_, id), acknowledged);

  auto belief_on_a = on_a.get(base + "/belief", alice_);
  ASSERT_EQ(belief_on_a.status, 200);
  // A watcher on A that has seen everything so far.
  std::int64_t seen = 0;
  {
    ws_client ws(a_.port(), base + "/ws?after=0", alice_);
    ASSERT_TRUE(ws.connected());
    while (seen < acknowledged) {
      auto f = ws.read(5s);
      ASSERT_TRUE(f) << "the resume stopped at " << seen;
      if (f->contains("seq")) seen = std::max<std::int64_t>(seen, (*f)["seq"].get<std::int64_t>());
    }
  }

  // kill -9 the owner mid-dialogue. B serves the session within 10 s.
  a_.kill_hard();
  const auto killed = std::chrono::steady_clock::now();
  http_result belief_on_b;
  ASSERT_TRUE(eventually(
      [&] {
        http_client c(b_.port());
        belief_on_b = c.get(base + "/belief", alice_);
        return belief_on_b.status == 200;
      },
      10s))
      << "last answer " << belief_on_b.status << " " << belief_on_b.body << "\n" << b_.log();
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - killed).count();
  EXPECT_LT(took, 10.0);
  RecordProperty("takeover_seconds", std::to_string(took));
  EXPECT_EQ(belief_on_b.json_body(), belief_on_a.json_body()) << "the belief replays identically";
  EXPECT_EQ(belief_on_b.header("x-d4gr-replica"), "b");
  EXPECT_EQ(last_seq_on(b_, id), acknowledged) << "every acknowledged event is kept";

  // New input is accepted by the new owner and continues the log.
  http_client on_b2(b_.port());
  auto more = on_b2.post(base + "/events", {{"readings", readings_of(6)}}, alice_);
  ASSERT_EQ(more.status, 200) << more.body;
  const auto now_last = last_seq_on(b_, id);
  EXPECT_GT(now_last, acknowledged);

  // The watcher reconnects (to B now) with after=the last seq it saw: it gets exactly
  // the rest, in order, nothing lost and nothing twice.
  ws_client again(b_.port(), base + "/ws?after=" + std::to_string(seen), alice_);
  ASSERT_TRUE(again.connected());
  std::int64_t next = seen + 1;
  while (next <= now_last) {
    auto f = again.read(5s);
    ASSERT_TRUE(f) << "missing seq " << next;
    if (!f->contains("seq")) continue;
    EXPECT_EQ((*f)["seq"].get<std::int64_t>(), next);
    ++next;
  }
  EXPECT_EQ(b_.terminate(), 0) << b_.log();
}

TEST_F(ReplicaTest, ACleanStopReleasesTheSessionsAtOnce) {
  ASSERT_TRUE(start(a_, "a")) << a_.log();
  ASSERT_TRUE(start(b_, "b")) << b_.log();
  const std::string id = create_on(a_);
  http_client on_a(a_.port());
  ASSERT_EQ(on_a.post("/v1/sessions/" + id + "/events", {{"readings", readings_of(0)}}, alice_).status, 200);
  ASSERT_EQ(a_.terminate(), 0) << a_.log();
  // Released at the stop: B claims it on the first request, well before the lease (2 s)
  // could have run out.
  const auto t0 = std::chrono::steady_clock::now();
  http_client on_b(b_.port());
  auto r = on_b.post("/v1/sessions/" + id + "/events", {{"readings", readings_of(1)}}, alice_);
  EXPECT_EQ(r.status, 200) << r.body;
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 1500ms);
  EXPECT_NE(b_.log().find("\"session claimed\""), std::string::npos);
  EXPECT_EQ(b_.terminate(), 0) << b_.log();
}

TEST_F(ReplicaTest, SessionsCreatedOnBothReplicasAreOwnedByTheirCreatorAndListedByBoth) {
  ASSERT_TRUE(start(a_, "a")) << a_.log();
  ASSERT_TRUE(start(b_, "b")) << b_.log();
  std::set<std::string> created;
  for (int i = 0; i < 4; ++i) created.insert(create_on(i % 2 ? b_ : a_));
  for (auto* s : {&a_, &b_}) {
    http_client c(s->port());
    auto list = c.get("/v1/sessions?user_id=alice", admin_);
    ASSERT_EQ(list.status, 200);
    std::set<std::string> ids;
    const json listing = list.json_body();
    for (const auto& x : listing["sessions"]) ids.insert(x.value("id", ""));
    EXPECT_EQ(ids, created);
  }
  // Each replica serves its own and redirects to the other's.
  for (const auto& id : created) {
    http_client ca(a_.port()), cb(b_.port());
    const int sa = ca.get("/v1/sessions/" + id + "/belief", alice_).status;
    const int sb = cb.get("/v1/sessions/" + id + "/belief", alice_).status;
    EXPECT_TRUE((sa == 200 && sb == 307) || (sa == 307 && sb == 200)) << id << ": " << sa << " / " << sb;
  }
  EXPECT_EQ(a_.terminate(), 0);
  EXPECT_EQ(b_.terminate(), 0);
}


TEST_F(ReplicaTest, APostgresRestartLongerThanTheLeaseIs503ThenBothReplicasServeAgain) {
  ASSERT_TRUE(start(a_, "a")) << a_.log();
  ASSERT_TRUE(start(b_, "b")) << b_.log();
  const std::string id = create_on(a_);
  const std::string events = "/v1/sessions/" + id + "/events";
  {
    http_client c(a_.port());
    ASSERT_EQ(c.post(events, {{"readings", readings_of(0)}}, alice_).status, 200);
  }
  const auto before = last_seq_on(a_, id);

  // The database goes away for longer than a lease: writes are refused with a retryable
  // 503 (never a 500), and nothing is half-written.
  ASSERT_TRUE(pg->kill_immediately()) << pg->error();
  {
    http_client c(a_.port());
    auto r = c.post(events, {{"readings", readings_of(1)}}, alice_);
    EXPECT_EQ(r.status, 503) << r.body;
    EXPECT_FALSE(r.header("retry-after").empty());
  }
  EXPECT_TRUE(eventually([&] {
    http_client c(a_.port());
    return c.get("/readyz", "").status == 503;
  }, 5s)) << "a replica that cannot renew its lease is not ready";
  std::this_thread::sleep_for(2500ms);  // the outage outlasts the 2 s lease
  ASSERT_TRUE(pg->start_again()) << pg->error();

  // Both come back by themselves; the session is served again (by A, which renews first,
  // or by B after a takeover — either way through the same request path), and the log
  // continues from what was acknowledged.
  http_result r;
  ASSERT_TRUE(eventually([&] {
    http_client c(a_.port());
    r = c.post(events, {{"readings", readings_of(1)}}, alice_);
    if (r.status == 307) {
      http_client cb(b_.port());
      r = cb.post(events, {{"readings", readings_of(1)}}, alice_);
    }
    return r.status == 200;
  }, 20s)) << r.status << " " << r.body << "\n" << a_.log();
  EXPECT_EQ(last_seq_on(b_, id), before + static_cast<std::int64_t>(r.json_body()["events"].size()));
  for (auto* s : {&a_, &b_})
    EXPECT_TRUE(eventually([&] {
      http_client c(s->port());
      return c.get("/readyz", "").status == 200;
    }, 10s));
  EXPECT_EQ(a_.terminate(), 0) << a_.log();
  EXPECT_EQ(b_.terminate(), 0) << b_.log();
}

}  // namespace
}  // namespace d4gr::test
