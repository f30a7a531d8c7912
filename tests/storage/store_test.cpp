// Store: sessions, the append-only history, tokens, durability (on both backends);
// backup and the WAL checkpoint (SQLite's).
#include "d4gr/storage/store.hpp"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <string>
#include <thread>

#include "d4gr/storage/sha256.hpp"
#include "d4gr/storage/sqlite.hpp"
#include "backends.hpp"
#include "temp_dir.hpp"

namespace d4gr::storage {
namespace {

using test::Backend;
using test::TempDir;
using test::TestDatabase;

SessionRecord make_session(const std::string& id, const std::string& user, std::int64_t created) {
  SessionRecord s;
  s.id = id;
  s.user_id = user;
  s.domain = "kitchen";
  s.policy = "d4gr";
  s.seed = 42;
  s.sensor_reliability = 0.9;
  s.created_at_ms = created;
  s.config = R"({"max_depth":3})";
  return s;
}

std::vector<EventRecord> make_events(std::int64_t first_seq, int count) {
  std::vector<EventRecord> events;
  for (int i = 0; i < count; ++i) {
    const std::int64_t seq = first_seq + i;
    events.push_back({seq, 1000 + seq, seq % 2 == 0 ? "question" : "sensor",
                      "{\"seq\":" + std::to_string(seq) + "}"});
  }
  return events;
}

std::vector<std::int64_t> seqs(const std::vector<EventRecord>& events) {
  std::vector<std::int64_t> out;
  for (const auto& e : events) out.push_back(e.seq);
  return out;
}

class StoreTest : public ::testing::TestWithParam<Backend> {
 protected:
  StoreTest() : db_(GetParam()), path_(db_.location()), store_(Store::open(path_)) {}

  TestDatabase db_;
  std::string path_;
  Store store_;
};
D4GR_ON_BOTH_BACKENDS(StoreTest);

// Backup and checkpoint are SQLite's (PostgreSQL: pg_dump, and its own checkpoints).
class SqliteStoreTest : public ::testing::Test {
 protected:
  SqliteStoreTest() : path_(dir_.file("d4gr.db")), store_(Store::open(path_)) {}

  TempDir dir_;
  std::string path_;
  Store store_;
};

// ---- sessions -------------------------------------------------------------------

TEST_P(StoreTest, CreateAndGetSession) {
  const SessionRecord s = make_session("s1", "alice", 100);
  ASSERT_TRUE(store_.create_session(s).ok());
  const auto got = store_.get_session("s1");
  ASSERT_TRUE(got.has_value());
  EXPECT_EQ(*got, s);
  EXPECT_FALSE(store_.get_session("nope").has_value());

  SessionRecord no_reliability = make_session("s2", "alice", 101);
  no_reliability.sensor_reliability.reset();
  ASSERT_TRUE(store_.create_session(no_reliability).ok());
  EXPECT_FALSE(store_.get_session("s2")->sensor_reliability.has_value());
}

TEST_P(StoreTest, DuplicateSessionFailsCleanly) {
  ASSERT_TRUE(store_.create_session(make_session("s1", "alice", 100)).ok());
  const Status again = store_.create_session(make_session("s1", "bob", 200));
  EXPECT_EQ(again, errc::already_exists) << again;
  EXPECT_EQ(store_.get_session("s1")->user_id, "alice");  // unchanged
}

TEST_P(StoreTest, InvalidSessionsAreRejected) {
  EXPECT_EQ(store_.create_session(make_session("", "alice", 1)), errc::invalid_argument);
  EXPECT_EQ(store_.create_session(make_session("s", "", 1)), errc::invalid_argument);
  SessionRecord ended = make_session("s", "alice", 1);
  ended.status = SessionStatus::ended;
  EXPECT_EQ(store_.create_session(ended), errc::invalid_argument);
  EXPECT_TRUE(store_.list_sessions({}).empty());
}

TEST_P(StoreTest, ListSessionsFiltersAndPages) {
  ASSERT_TRUE(store_.create_session(make_session("a1", "alice", 1)).ok());
  ASSERT_TRUE(store_.create_session(make_session("b1", "bob", 2)).ok());
  ASSERT_TRUE(store_.create_session(make_session("a2", "alice", 3)).ok());
  ASSERT_TRUE(store_.create_session(make_session("c1", "carol", 4)).ok());
  ASSERT_TRUE(store_.end_session("a1", 50).ok());

  auto ids = [](const std::vector<SessionRecord>& sessions) {
    std::vector<std::string> out;
    for (const auto& s : sessions) out.push_back(s.id);
    return out;
  };
  EXPECT_EQ(ids(store_.list_sessions({})), (std::vector<std::string>{"a1", "b1", "a2", "c1"}));

  SessionFilter users;
  users.user_ids = std::set<std::string>{"alice", "carol"};
  EXPECT_EQ(ids(store_.list_sessions(users)), (std::vector<std::string>{"a1", "a2", "c1"}));

  SessionFilter nobody;
  nobody.user_ids = std::set<std::string>{};
  EXPECT_TRUE(store_.list_sessions(nobody).empty());

  SessionFilter open_alice;
  open_alice.user_ids = std::set<std::string>{"alice"};
  open_alice.status = SessionStatus::open;
  EXPECT_EQ(ids(store_.list_sessions(open_alice)), (std::vector<std::string>{"a2"}));

  SessionFilter ended;
  ended.status = SessionStatus::ended;
  EXPECT_EQ(ids(store_.list_sessions(ended)), (std::vector<std::string>{"a1"}));

  SessionFilter page;
  page.limit = 2;
  page.offset = 1;
  EXPECT_EQ(ids(store_.list_sessions(page)), (std::vector<std::string>{"b1", "a2"}));
  page.limit = -5;
  EXPECT_TRUE(store_.list_sessions(page).empty());
}

TEST_P(StoreTest, EndSession) {
  ASSERT_TRUE(store_.create_session(make_session("s1", "alice", 1)).ok());
  ASSERT_TRUE(store_.create_session(make_session("s2", "alice", 2)).ok());
  EXPECT_EQ(store_.count_open_sessions_for_user("alice"), 2);

  EXPECT_TRUE(store_.end_session("s1", 77).ok());
  const auto s1 = store_.get_session("s1");
  EXPECT_EQ(s1->status, SessionStatus::ended);
  EXPECT_EQ(s1->ended_at_ms, 77);
  EXPECT_EQ(store_.count_open_sessions_for_user("alice"), 1);
  EXPECT_EQ(store_.count_open_sessions_for_user("bob"), 0);

  EXPECT_EQ(store_.end_session("s1", 99), errc::session_ended);
  EXPECT_EQ(store_.get_session("s1")->ended_at_ms, 77);  // the first end is kept
  EXPECT_EQ(store_.end_session("nope", 99), errc::not_found);

  const auto open = store_.open_sessions();
  ASSERT_EQ(open.size(), 1U);
  EXPECT_EQ(open[0].id, "s2");
}

// ---- the history ------------------------------------------------------------------

TEST_P(StoreTest, AppendAndPageThroughHistory) {
  ASSERT_TRUE(store_.create_session(make_session("s1", "alice", 1)).ok());
  ASSERT_TRUE(store_.create_session(make_session("s2", "bob", 2)).ok());
  ASSERT_TRUE(store_.append_sync({"s1", make_events(1, 3), {}}).ok());
  ASSERT_TRUE(store_.append_sync({"s2", make_events(1, 2), {}}).ok());
  ASSERT_TRUE(store_.append_sync({"s1", make_events(4, 4), {}}).ok());
  ASSERT_TRUE(store_.append_sync({"s1", make_events(8, 3), {}}).ok());

  EXPECT_EQ(store_.get_session("s1")->last_seq, 10);
  EXPECT_EQ(store_.get_session("s2")->last_seq, 2);

  EXPECT_EQ(seqs(store_.history("s1", 0, 4)), (std::vector<std::int64_t>{1, 2, 3, 4}));
  EXPECT_EQ(seqs(store_.history("s1", 4, 4)), (std::vector<std::int64_t>{5, 6, 7, 8}));
  EXPECT_EQ(seqs(store_.history("s1", 8, 100)), (std::vector<std::int64_t>{9, 10}));
  EXPECT_TRUE(store_.history("s1", 10, 100).empty());
  EXPECT_TRUE(store_.history("s1", 0, 0).empty());
  EXPECT_TRUE(store_.history("nope", 0, 10).empty());

  const auto all = store_.all_events("s1");
  ASSERT_EQ(all.size(), 10U);
  EXPECT_EQ(all, [] {
    auto expected = make_events(1, 10);
    return expected;
  }());
  EXPECT_EQ(seqs(store_.all_events("s2")), (std::vector<std::int64_t>{1, 2}));
}

TEST_P(StoreTest, HistoryLimitIsClampedToMaxPage) {
  StoreOptions options;
  options.max_page = 3;
  Store store = Store::open(db_.location("small_pages"), options);
  ASSERT_TRUE(store.create_session(make_session("s1", "alice", 1)).ok());
  ASSERT_TRUE(store.append_sync({"s1", make_events(1, 5), {}}).ok());
  EXPECT_EQ(store.history("s1", 0, 1000).size(), 3U);
  EXPECT_EQ(store.all_events("s1").size(), 5U);  // replay is never paged
}

TEST_P(StoreTest, NonConsecutiveSequenceIsRejectedAndNothingWritten) {
  ASSERT_TRUE(store_.create_session(make_session("s1", "alice", 1)).ok());
  ASSERT_TRUE(store_.append_sync({"s1", make_events(1, 2), {}}).ok());

  // Gap after last_seq (checked by the writer against the database).
  const Status gap = store_.append_sync({"s1", make_events(4, 2), {}});
  EXPECT_EQ(gap, errc::bad_sequence) << gap;
  EXPECT_NE(gap.message().find("expected seq 3"), std::string::npos) << gap;
  // A repeat of an existing seq.
  EXPECT_EQ(store_.append_sync({"s1", make_events(2, 2), {}}), errc::bad_sequence);
  // A gap inside one request (refused before it is queued).
  std::vector<EventRecord> holey = make_events(3, 3);
  holey[2].seq = 9;
  EXPECT_EQ(store_.append_sync({"s1", holey, {}}), errc::bad_sequence);
  // seq 0 is never valid.
  ASSERT_TRUE(store_.create_session(make_session("s2", "alice", 2)).ok());
  EXPECT_EQ(store_.append_sync({"s2", make_events(0, 1), {}}), errc::bad_sequence);

  EXPECT_EQ(store_.get_session("s1")->last_seq, 2);
  EXPECT_EQ(seqs(store_.all_events("s1")), (std::vector<std::int64_t>{1, 2}));
  EXPECT_TRUE(store_.all_events("s2").empty());
  EXPECT_EQ(store_.get_session("s2")->last_seq, 0);

  // The correct next request still goes through.
  EXPECT_TRUE(store_.append_sync({"s1", make_events(3, 1), {}}).ok());
}

TEST_P(StoreTest, AppendToUnknownOrEndedSessionFails) {
  EXPECT_EQ(store_.append_sync({"ghost", make_events(1, 1), {}}), errc::not_found);
  ASSERT_TRUE(store_.create_session(make_session("s1", "alice", 1)).ok());
  ASSERT_TRUE(store_.end_session("s1", 5).ok());
  EXPECT_EQ(store_.append_sync({"s1", make_events(1, 1), {}}), errc::session_ended);
  EXPECT_TRUE(store_.all_events("s1").empty());
  EXPECT_EQ(store_.append_sync({"", make_events(1, 1), {}}), errc::invalid_argument);
  EXPECT_EQ(store_.append_sync({"s1", {}, {}}), errc::invalid_argument);
}

TEST_P(StoreTest, AppendCanEndTheSessionAtomically) {
  ASSERT_TRUE(store_.create_session(make_session("s1", "alice", 1)).ok());
  ASSERT_TRUE(store_.append_sync({"s1", make_events(1, 2), 500}).ok());
  const auto s = store_.get_session("s1");
  EXPECT_EQ(s->status, SessionStatus::ended);
  EXPECT_EQ(s->ended_at_ms, 500);
  EXPECT_EQ(s->last_seq, 2);
  EXPECT_EQ(store_.all_events("s1").size(), 2U);
  EXPECT_TRUE(store_.open_sessions().empty());
}

// ---- durability -------------------------------------------------------------------

class StoreDurability : public ::testing::TestWithParam<Backend> {};
D4GR_ON_BOTH_BACKENDS(StoreDurability);

TEST_P(StoreDurability, AppendSyncSurvivesReopen) {
  TestDatabase db(GetParam());
  const std::string path = db.location();
  {
    Store store = Store::open(path);
    ASSERT_TRUE(store.create_session(make_session("s1", "alice", 1)).ok());
    ASSERT_TRUE(store.append_sync({"s1", make_events(1, 5), {}}).ok());
  }
  Store fresh = Store::open(path);
  EXPECT_EQ(fresh.all_events("s1"), make_events(1, 5));
  EXPECT_EQ(fresh.get_session("s1")->last_seq, 5);
  ASSERT_EQ(fresh.open_sessions().size(), 1U);
}

TEST_P(StoreDurability, AcknowledgedAppendSurvivesAProcessCrash) {
  TestDatabase db(GetParam());
  const std::string path = db.location();
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    // The "server": acknowledge, then die without any shutdown (no stop, no close,
    // no checkpoint — the events are only in the WAL).
    int code = 1;
    try {
      Store store = Store::open(path);
      if (store.create_session(make_session("s1", "alice", 1)).ok() &&
          store.append_sync({"s1", make_events(1, 3), {}}).ok()) {
        code = 0;
      }
      ::_exit(code);
    } catch (...) {
      ::_exit(2);
    }
  }
  int wstatus = 0;
  ASSERT_EQ(::waitpid(child, &wstatus, 0), child);
  ASSERT_TRUE(WIFEXITED(wstatus));
  ASSERT_EQ(WEXITSTATUS(wstatus), 0);

  Store restarted = Store::open(path);
  const auto open = restarted.open_sessions();
  ASSERT_EQ(open.size(), 1U);
  EXPECT_EQ(open[0].last_seq, 3);
  EXPECT_EQ(restarted.all_events("s1"), make_events(1, 3));
}

// ---- tokens -----------------------------------------------------------------------

TokenRecord make_token(const std::string& id, const std::string& secret, TokenScope scope,
                       std::vector<std::string> users) {
  TokenRecord t;
  t.id = id;
  t.hash = sha256_hex(secret);
  t.scope = scope;
  t.created_at_ms = 10;
  t.label = id + " label";
  t.user_ids = std::move(users);
  return t;
}

TEST_P(StoreTest, TokensAreFoundByHashWithTheirUsers) {
  ASSERT_TRUE(store_.create_token(make_token("adm", "secret-admin", TokenScope::admin, {})).ok());
  ASSERT_TRUE(store_.create_token(make_token("dev", "secret-dev", TokenScope::device, {"alice"})).ok());
  ASSERT_TRUE(store_.create_token(
      make_token("care", "secret-care", TokenScope::caregiver, {"carol", "alice", "carol"})).ok());

  const auto dev = store_.find_token_by_hash(sha256_hex("secret-dev"));
  ASSERT_TRUE(dev.has_value());
  EXPECT_EQ(dev->id, "dev");
  EXPECT_EQ(dev->scope, TokenScope::device);
  EXPECT_EQ(dev->label, "dev label");
  EXPECT_EQ(dev->user_ids, (std::vector<std::string>{"alice"}));
  EXPECT_FALSE(dev->revoked());

  const auto care = store_.find_token_by_hash(sha256_hex("secret-care"));
  ASSERT_TRUE(care.has_value());
  EXPECT_EQ(care->user_ids, (std::vector<std::string>{"alice", "carol"}));

  const auto admin = store_.find_token_by_hash(sha256_hex("secret-admin"));
  ASSERT_TRUE(admin.has_value());
  EXPECT_EQ(admin->scope, TokenScope::admin);
  EXPECT_TRUE(admin->user_ids.empty());

  EXPECT_FALSE(store_.find_token_by_hash(sha256_hex("wrong")).has_value());
  EXPECT_FALSE(store_.find_token_by_hash("secret-dev").has_value());  // the secret is not stored

  const auto all = store_.list_tokens();
  ASSERT_EQ(all.size(), 3U);
  EXPECT_EQ(all[0].id, "adm");
  EXPECT_EQ(all[1].id, "care");
  EXPECT_EQ(all[1].user_ids, (std::vector<std::string>{"alice", "carol"}));
}

TEST_P(StoreTest, SecretsAreNeverWrittenToTheFile) {
  ASSERT_TRUE(store_.create_token(make_token("dev", "very-secret-token-xyz", TokenScope::device,
                                             {"alice"})).ok());
  // (The hash is ours, hex only: safe to write into the test's SQL.)
  const std::string by_hash =
      "SELECT count(*) FROM tokens WHERE hash = '" + sha256_hex("very-secret-token-xyz") + "'";
  EXPECT_EQ(db_.query_int64("d4gr", by_hash, by_hash), 1);
  EXPECT_EQ(db_.query_int64(
                "d4gr", "SELECT count(*) FROM tokens WHERE instr(hash || label || id, 'very-secret') > 0",
                "SELECT count(*) FROM tokens WHERE strpos(hash || label || id, 'very-secret') > 0"),
            0);
}

TEST_P(StoreTest, InvalidTokensAreRejected) {
  EXPECT_EQ(store_.create_token(make_token("d", "s1", TokenScope::device, {})), errc::invalid_argument);
  EXPECT_EQ(store_.create_token(make_token("d", "s1", TokenScope::device, {"a", "b"})),
            errc::invalid_argument);
  EXPECT_EQ(store_.create_token(make_token("a", "s2", TokenScope::admin, {"a"})), errc::invalid_argument);
  TokenRecord plain = make_token("p", "s3", TokenScope::admin, {});
  plain.hash = "not-a-hash";
  EXPECT_EQ(store_.create_token(plain), errc::invalid_argument);
  plain.hash = std::string(64, 'A');  // upper-case hex is not what sha256_hex produces
  EXPECT_EQ(store_.create_token(plain), errc::invalid_argument);
  EXPECT_TRUE(store_.list_tokens().empty());

  ASSERT_TRUE(store_.create_token(make_token("t1", "same", TokenScope::admin, {})).ok());
  EXPECT_EQ(store_.create_token(make_token("t2", "same", TokenScope::admin, {})), errc::already_exists);
  EXPECT_EQ(store_.create_token(make_token("t1", "other", TokenScope::admin, {})), errc::already_exists);
  EXPECT_EQ(store_.list_tokens().size(), 1U);
}

TEST_P(StoreTest, RevokeToken) {
  ASSERT_TRUE(store_.create_token(make_token("dev", "s", TokenScope::device, {"alice"})).ok());
  EXPECT_TRUE(store_.revoke_token("dev", 500).ok());
  auto token = store_.find_token_by_hash(sha256_hex("s"));
  ASSERT_TRUE(token.has_value());
  EXPECT_TRUE(token->revoked());
  EXPECT_EQ(token->revoked_at_ms, 500);
  EXPECT_TRUE(store_.revoke_token("dev", 900).ok());
  EXPECT_EQ(store_.find_token_by_hash(sha256_hex("s"))->revoked_at_ms, 500);
  EXPECT_EQ(store_.revoke_token("nope", 1), errc::not_found);
}

// ---- backup and checkpoint ----------------------------------------------------------

TEST_F(SqliteStoreTest, BackupOpensWithTheSameRows) {
  ASSERT_TRUE(store_.create_session(make_session("s1", "alice", 1)).ok());
  ASSERT_TRUE(store_.create_session(make_session("s2", "bob", 2)).ok());
  ASSERT_TRUE(store_.append_sync({"s1", make_events(1, 20), {}}).ok());
  ASSERT_TRUE(store_.append_sync({"s2", make_events(1, 3), 99}).ok());
  ASSERT_TRUE(store_.create_token(make_token("dev", "s", TokenScope::device, {"alice"})).ok());

  const std::string backup_path = dir_.file("backup.db");
  const Status status = store_.backup_to(backup_path);
  ASSERT_TRUE(status.ok()) << status;
  EXPECT_FALSE(std::filesystem::exists(backup_path + ".partial"));
  // One self-contained file: nothing left in a side WAL.
  EXPECT_FALSE(std::filesystem::exists(backup_path + "-wal"));

  Store copy = Store::open(backup_path);
  EXPECT_EQ(copy.list_sessions({}), store_.list_sessions({}));
  EXPECT_EQ(copy.all_events("s1"), store_.all_events("s1"));
  EXPECT_EQ(copy.all_events("s2"), store_.all_events("s2"));
  EXPECT_EQ(copy.list_tokens(), store_.list_tokens());
}

TEST_F(SqliteStoreTest, BackupWhileWritingIsConsistent) {
  ASSERT_TRUE(store_.create_session(make_session("s1", "alice", 1)).ok());
  std::atomic<bool> done{false};
  std::thread writer([&] {
    for (std::int64_t seq = 1; seq <= 300; ++seq) {
      if (!store_.append_sync({"s1", make_events(seq, 1), {}}).ok()) break;
    }
    done = true;
  });
  int backups = 0;
  do {
    // (std::string{"b"} += ...: GCC 12 -O3 warns falsely (-Wrestrict) on "b" + string.)
    std::string name{"backup-"};
    name += std::to_string(backups++);
    name += ".db";
    const std::string path = dir_.file(name);
    ASSERT_TRUE(store_.backup_to(path).ok());
    Store copy = Store::open(path);
    const auto session = copy.get_session("s1");
    ASSERT_TRUE(session.has_value());
    // A snapshot: the session row and its events agree.
    EXPECT_EQ(static_cast<std::int64_t>(copy.all_events("s1").size()), session->last_seq);
  } while (!done && backups < 50);
  writer.join();
  EXPECT_EQ(store_.get_session("s1")->last_seq, 300);
}

TEST_F(SqliteStoreTest, BackupToAnUnwritablePlaceFailsCleanly) {
  const Status status = store_.backup_to(dir_.file("no/such/dir/backup.db"));
  EXPECT_FALSE(status.ok());
}

TEST_F(SqliteStoreTest, CheckpointTruncatesTheWal) {
  ASSERT_TRUE(store_.create_session(make_session("s1", "alice", 1)).ok());
  ASSERT_TRUE(store_.append_sync({"s1", make_events(1, 50), {}}).ok());
  ASSERT_GT(std::filesystem::file_size(path_ + "-wal"), 0U);
  const Status status = store_.checkpoint();
  ASSERT_TRUE(status.ok()) << status;
  EXPECT_EQ(std::filesystem::file_size(path_ + "-wal"), 0U);
  EXPECT_EQ(store_.all_events("s1").size(), 50U);
}

TEST(PostgreSQLStore, BackupIsNotSupportedAndCheckpointIsANoOp) {
  TestDatabase db(Backend::postgresql);
  Store store = Store::open(db.location());
  ASSERT_TRUE(store.create_session(make_session("s1", "alice", 1)).ok());
  TempDir dir;
  const Status backup = store.backup_to(dir.file("backup.db"));
  EXPECT_EQ(backup, errc::not_supported) << backup;
  EXPECT_NE(backup.message().find("pg_dump"), std::string::npos) << backup;
  EXPECT_FALSE(std::filesystem::exists(dir.file("backup.db")));
  EXPECT_TRUE(store.checkpoint().ok());
  EXPECT_TRUE(store.get_session("s1").has_value());
}


// The PostgreSQL writer sends a request's events as array literals: every byte of a kind
// or payload must come back exactly, whatever quoting it holds.
TEST_P(StoreTest, PayloadsAndKindsKeepEveryByteThroughAppend) {
  ASSERT_TRUE(store_.create_session(make_session("s1", "u1", 1)).ok());
  const std::vector<std::string> payloads = {
      R"({"text":"say \"yes\", then \\ and {braces}, [1,2]"})",
      "{\"nl\":\"a\\nb\",\"tab\":\"\t\",\"raw\":\"line\nbreak\"}",
      "{\"u\":\"caf\xc3\xa9 \xe2\x98\x95\"}",
      R"(\"})",
      "NULL",
      "",
      "{\"comma,\":\"}\",\"quote\":\"\\\"\"}",
  };
  AppendRequest request;
  request.session_id = "s1";
  for (std::size_t i = 0; i < payloads.size(); ++i)
    request.events.push_back({static_cast<std::int64_t>(i) + 1, 10, i % 2 ? "kind \"x\"" : "k,{}\\", payloads[i]});
  ASSERT_TRUE(store_.append_sync(request).ok());
  const auto back = store_.all_events("s1");
  ASSERT_EQ(back.size(), payloads.size());
  for (std::size_t i = 0; i < payloads.size(); ++i) EXPECT_EQ(back[i], request.events[i]) << i;
  EXPECT_EQ(store_.get_session("s1")->last_seq, static_cast<std::int64_t>(payloads.size()));
}

}  // namespace
}  // namespace d4gr::storage
