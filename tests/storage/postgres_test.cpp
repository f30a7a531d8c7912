// What only the PostgreSQL backend has: its migrations, its error mapping, two stores on
// one database, a read-only server, and the server killed mid-append.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "backends.hpp"
#include "d4gr/storage/postgres.hpp"
#include "d4gr/storage/schema.hpp"
#include "d4gr/storage/store.hpp"

namespace d4gr::storage {
namespace {

using test::Backend;
using test::TestDatabase;

SessionRecord make_session(const std::string& id) {
  SessionRecord s;
  s.id = id;
  s.user_id = "user-" + id;
  s.domain = "kitchen";
  s.policy = "d4gr";
  s.created_at_ms = 1000;
  return s;
}

AppendRequest one_event(const std::string& session, std::int64_t seq) {
  return {session, {{seq, 2000 + seq, "sensor", "{\"seq\":" + std::to_string(seq) + "}"}}, {}};
}

bool eventually(const std::function<bool()>& done,
                std::chrono::seconds timeout = std::chrono::seconds(60)) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return done();
}

StoreOptions fast_probe_options() {
  StoreOptions options;
  options.probe_interval = std::chrono::milliseconds(50);
  return options;
}

// ---- schema -------------------------------------------------------------------------

TEST(PostgreSQLSchema, FreshDatabaseGetsEveryVersionAndTheStoreSaysHowItRuns) {
  TestDatabase db(Backend::postgresql);
  Store store = Store::open(db.location());
  PgConnection raw(db.location());
  const PgResult versions = raw.query("SELECT version, name FROM schema_version ORDER BY version");
  ASSERT_EQ(versions.rows(), latest_schema_version());
  for (int i = 0; i < versions.rows(); ++i) {
    EXPECT_EQ(versions.int64(i, 0), i + 1);
    EXPECT_EQ(versions.text(i, 1), postgres_migrations()[static_cast<std::size_t>(i)].name);
  }
  EXPECT_EQ(schema_version(raw), latest_schema_version());
  const StoreInfo info = store.info();
  EXPECT_EQ(info.backend, "postgresql");
  EXPECT_EQ(info.journal_mode, "postgresql");
  EXPECT_EQ(info.schema_version, latest_schema_version());
  EXPECT_EQ(info.synchronous, 2);  // fsync on, synchronous_commit on
  EXPECT_TRUE(info.foreign_keys);
  EXPECT_EQ(info.busy_timeout_ms, 5000);
  EXPECT_GE(info.server_version, 120000);
  EXPECT_EQ(info.path.rfind("postgresql://", 0), 0U) << info.path;

  // Reopening changes nothing.
  Store again = Store::open(db.location());
  EXPECT_EQ(raw.query("SELECT version FROM schema_version").rows(), latest_schema_version());
}

TEST(PostgreSQLSchema, EventsAreAppendOnly) {
  TestDatabase db(Backend::postgresql);
  {
    Store store = Store::open(db.location());
    ASSERT_TRUE(store.create_session(make_session("s1")).ok());
    ASSERT_TRUE(store.append_sync(one_event("s1", 1)).ok());
  }
  PgConnection raw(db.location());
  for (const char* sql : {"UPDATE events SET payload = '{}'", "DELETE FROM events",
                          "TRUNCATE events", "DELETE FROM sessions"}) {
    try {
      raw.exec(sql);
      ADD_FAILURE() << sql << " was allowed";
    } catch (const StorageError& error) {
      EXPECT_FALSE(error.sqlstate().empty()) << error.what();
    }
  }
  EXPECT_EQ(raw.query_text("SELECT count(*) FROM events"), "1");
}

TEST(PostgreSQLSchema, ANewerDatabaseIsRefused) {
  TestDatabase db(Backend::postgresql);
  { Store store = Store::open(db.location()); }
  PgConnection raw(db.location());
  raw.query("INSERT INTO schema_version (version, name) VALUES ($1, $2)",
            PgParams{}.int64(latest_schema_version() + 1).text("from the future"));
  try {
    Store store = Store::open(db.location());
    FAIL() << "a newer schema opened";
  } catch (const StorageError& error) {
    EXPECT_EQ(error.code(), errc::schema_too_new) << error.what();
  }
}

TEST(PostgreSQLSchema, AVersionOneDatabaseMigratesAndKeepsItsRows) {
  TestDatabase db(Backend::postgresql);
  {
    PgConnection raw(db.location());
    ASSERT_EQ(migrate_to(raw, 1), 1);
    raw.exec(
        "INSERT INTO sessions (id, user_id, domain, policy, seed, status, created_at_ms) "
        "VALUES ('old', 'u1', 'kitchen', 'd4gr', 7, 'open', 5)");
  }
  Store store = Store::open(db.location());
  const auto old = store.get_session("old");
  ASSERT_TRUE(old.has_value());
  EXPECT_EQ(old->seed, 7);
  EXPECT_EQ(old->domain_sha256, std::nullopt);
  EXPECT_EQ(store.info().schema_version, latest_schema_version());
  EXPECT_TRUE(store.append_sync(one_event("old", 1)).ok());
}

TEST(PostgreSQLSchema, AnUnreachableServerFailsOpenWithUnavailable) {
  // Port 1 on loopback: nothing listens there.
  try {
    Store store = Store::open("postgresql://d4gr@127.0.0.1:1/d4gr_test?connect_timeout=2");
    FAIL() << "opened a store with no server";
  } catch (const StorageError& error) {
    EXPECT_EQ(error.code(), errc::unavailable) << error.what();
    EXPECT_NE(std::string(error.what()).find("cannot connect"), std::string::npos) << error.what();
  }
}

// ---- errors and URLs ----------------------------------------------------------------

TEST(PostgreSQLErrors, SqlstatesMapToTheStorageCodes) {
  EXPECT_EQ(errc_from_sqlstate("23505"), errc::already_exists);
  EXPECT_EQ(errc_from_sqlstate("23503"), errc::not_found);
  EXPECT_EQ(errc_from_sqlstate("23514"), errc::invalid_argument);
  EXPECT_EQ(errc_from_sqlstate("22021"), errc::invalid_argument);
  for (const char* s : {"25006", "08006", "08001", "53100", "53300", "57P01", "57P02", "57P03", "58030"}) {
    EXPECT_EQ(errc_from_sqlstate(s), errc::unavailable) << s;
  }
  for (const char* s : {"40001", "40P01", "55P03", "57014"}) EXPECT_EQ(errc_from_sqlstate(s), errc::busy) << s;
  for (const char* s : {"42601", "XX000", "P0001", "", "abc"}) EXPECT_EQ(errc_from_sqlstate(s), errc::io_error) << s;
  EXPECT_STREQ(to_string(errc::not_supported), "not_supported");
}

TEST(PostgreSQLErrors, UrlsAreRecognisedAndPasswordsNeverShown) {
  EXPECT_TRUE(is_postgres_url("postgresql://h/db"));
  EXPECT_TRUE(is_postgres_url("postgres://h/db"));
  EXPECT_FALSE(is_postgres_url("/var/lib/d4gr/d4gr.db"));
  EXPECT_FALSE(is_postgres_url("postgresql.db"));
  EXPECT_EQ(redact_postgres_url("postgresql://d4gr:s3cret@db:5432/d4gr"), "postgresql://d4gr:***@db:5432/d4gr");
  EXPECT_EQ(redact_postgres_url("postgresql://db/d4gr?sslmode=require&password=s3cret"),
            "postgresql://db/d4gr?sslmode=require&password=***");
  EXPECT_EQ(redact_postgres_url("postgresql://d4gr@db/d4gr"), "postgresql://d4gr@db/d4gr");
}

// ---- two stores on one database (two replicas) --------------------------------------

TEST(PostgreSQLStore, TwoStoresOnOneDatabaseNeverInterleaveASession) {
  TestDatabase db(Backend::postgresql);
  Store a = Store::open(db.location());
  Store b = Store::open(db.location());
  ASSERT_TRUE(a.create_session(make_session("s1")).ok());
  EXPECT_EQ(b.create_session(make_session("s1")), errc::already_exists);
  ASSERT_TRUE(b.get_session("s1").has_value());  // one database: B sees A's session

  // Both race for the same seqs; each seq is taken exactly once.
  constexpr int rounds = 100;
  std::atomic<int> a_won{0}, b_won{0};
  auto race = [&](Store& store, std::atomic<int>& won) {
    for (std::int64_t seq = 1; seq <= rounds; ++seq) {
      const Status st = store.append_sync(one_event("s1", seq));
      if (st.ok()) {
        ++won;
      } else {
        EXPECT_EQ(st, errc::bad_sequence) << st;
      }
    }
  };
  std::thread ta([&] { race(a, a_won); });
  std::thread tb([&] { race(b, b_won); });
  ta.join();
  tb.join();
  EXPECT_EQ(a_won + b_won, rounds);
  const auto events = a.all_events("s1");
  ASSERT_EQ(events.size(), static_cast<std::size_t>(rounds));
  for (std::size_t i = 0; i < events.size(); ++i) EXPECT_EQ(events[i], one_event("s1", static_cast<std::int64_t>(i) + 1).events[0]);
  EXPECT_EQ(b.get_session("s1")->last_seq, rounds);
}

// ---- faults -------------------------------------------------------------------------

// ALTER SYSTEM on the run's server, undone however the test ends.
class ReadOnlyServer {
 public:
  explicit ReadOnlyServer(const std::string& url) : admin_(url) {
    // This session stays writable whatever the server's default becomes.
    admin_.exec("SET default_transaction_read_only = off");
    set(true);
  }
  ~ReadOnlyServer() {
    try {
      set(false);
    } catch (const StorageError&) {
    }
  }
  void set(bool read_only) {
    admin_.exec(read_only ? "ALTER SYSTEM SET default_transaction_read_only = on"
                          : "ALTER SYSTEM RESET default_transaction_read_only");
    admin_.exec("SELECT pg_reload_conf()");
  }

 private:
  PgConnection admin_;
};

TEST(PostgreSQLFaults, AReadOnlyServerMakesWritesUnavailableAndTheyResumeByThemselves) {
  TestDatabase db(Backend::postgresql);
  Store store = Store::open(db.location(), fast_probe_options());
  ASSERT_TRUE(store.create_session(make_session("s1")).ok());
  ASSERT_TRUE(store.append_sync(one_event("s1", 1)).ok());
  {
    ReadOnlyServer read_only(db.location());
    // The reload reaches the writer's backend process asynchronously; poll.
    std::int64_t next = 2;
    Status failure;
    ASSERT_TRUE(eventually([&] {
      const Status st = store.append_sync(one_event("s1", next));
      if (st.ok()) ++next;
      failure = st;
      return !st.ok();
    }));
    EXPECT_EQ(failure, errc::unavailable) << failure;
    EXPECT_NE(failure.message().find("read-only"), std::string::npos) << failure;
    EXPECT_FALSE(store.health().writable);
    EXPECT_EQ(store.create_session(make_session("s2")), errc::unavailable);
    EXPECT_EQ(store.get_session("s1")->last_seq, next - 1);  // reads keep working
    ASSERT_TRUE(eventually([&] { return store.health().probes >= 2; }));
    EXPECT_FALSE(store.health().writable);
    EXPECT_NE(store.health().last_probe_error.find("read-only"), std::string::npos)
        << store.health().last_probe_error;
    read_only.set(false);
    ASSERT_TRUE(eventually([&] { return store.health().writable; }))
        << store.health().last_probe_error;
    EXPECT_TRUE(store.append_sync(one_event("s1", next)).ok());
  }
  EXPECT_TRUE(store.create_session(make_session("s2")).ok());
}

TEST(PostgreSQLFaults, TheServerKilledMidAppendLosesNoAcknowledgedEvent) {
  test::PostgresServer* server = test::postgres_server();
  ASSERT_NE(server, nullptr);
  TestDatabase db(Backend::postgresql);
  const std::string url = db.location();
  constexpr int sessions = 4;
  std::vector<std::int64_t> acked(sessions, 0);
  Store store = Store::open(url, fast_probe_options());
  for (int s = 0; s < sessions; ++s) ASSERT_TRUE(store.create_session(make_session("s" + std::to_string(s))).ok());

  std::atomic<int> total{0};
  std::vector<Status> failures(sessions);
  std::vector<std::thread> writers;
  for (int s = 0; s < sessions; ++s) {
    writers.emplace_back([&, s] {
      const std::string id = "s" + std::to_string(s);
      for (;;) {
        const Status st = store.append_sync(one_event(id, acked[s] + 1));
        if (!st.ok()) {
          failures[s] = st;
          return;
        }
        ++acked[s];
        ++total;
      }
    });
  }
  // Kill it while the writers are busy appending.
  ASSERT_TRUE(eventually([&] { return total.load() >= 200; }));
  ASSERT_TRUE(server->kill_immediately());
  for (auto& t : writers) t.join();
  for (int s = 0; s < sessions; ++s) EXPECT_EQ(failures[s], errc::unavailable) << failures[s];
  EXPECT_FALSE(store.health().writable);
  EXPECT_EQ(store.append(one_event("s0", acked[0] + 1), nullptr), errc::unavailable);
  try {
    (void)store.get_session("s0");
    ADD_FAILURE() << "a read answered with the server down";
  } catch (const StorageError& error) {
    EXPECT_EQ(error.code(), errc::unavailable) << error.what();
  }

  ASSERT_TRUE(server->start_again());
  ASSERT_TRUE(eventually([&] { return store.health().writable; })) << store.health().last_probe_error;
  for (int s = 0; s < sessions; ++s) {
    const std::string id = "s" + std::to_string(s);
    // Every acknowledged event, in order; the one request in flight may or may not be in.
    const auto events = store.all_events(id);
    ASSERT_GE(static_cast<std::int64_t>(events.size()), acked[s]) << id;
    ASSERT_LE(static_cast<std::int64_t>(events.size()), acked[s] + 1) << id;
    for (std::size_t i = 0; i < events.size(); ++i) {
      EXPECT_EQ(events[i], one_event(id, static_cast<std::int64_t>(i) + 1).events[0]) << id;
    }
    const std::int64_t last = store.get_session(id)->last_seq;
    EXPECT_EQ(last, static_cast<std::int64_t>(events.size())) << id;
    // Writes resume: the next seq after what is in the log.
    const Status st = store.append_sync(one_event(id, last + 1));
    EXPECT_TRUE(st.ok()) << id << ": " << st;
  }
}

TEST(PostgreSQLFaults, ARestartWhileIdleCostsNoRequest) {
  test::PostgresServer* server = test::postgres_server();
  ASSERT_NE(server, nullptr);
  TestDatabase db(Backend::postgresql);
  Store store = Store::open(db.location(), fast_probe_options());
  ASSERT_TRUE(store.create_session(make_session("s1")).ok());
  ASSERT_TRUE(store.append_sync(one_event("s1", 1)).ok());
  ASSERT_TRUE(server->kill_immediately());
  ASSERT_TRUE(server->start_again());
  // The dead connections are noticed before anything is sent on them and replaced.
  const Status st = store.append_sync(one_event("s1", 2));
  EXPECT_TRUE(st.ok()) << st;
  EXPECT_TRUE(store.health().writable) << store.health().reason;
  EXPECT_EQ(store.health().transitions, 0U);
  EXPECT_EQ(store.all_events("s1").size(), 2U);
  EXPECT_TRUE(store.create_session(make_session("s2")).ok());
}

}  // namespace
}  // namespace d4gr::storage
