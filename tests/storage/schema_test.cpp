// The schema: migrations, pragmas, append-only triggers, foreign keys.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <stdlib.h>

#include <filesystem>
#include <string>

#include "d4gr/storage/error.hpp"
#include "d4gr/storage/schema.hpp"
#include "d4gr/storage/sha256.hpp"
#include "d4gr/storage/sqlite.hpp"
#include "d4gr/storage/store.hpp"
#include "temp_dir.hpp"

namespace d4gr::storage {
namespace {

using test::TempDir;

std::string schema_text(Database& db) {
  std::string out;
  Statement st(db, "SELECT type, name, sql FROM sqlite_master ORDER BY type, name");
  while (st.step()) out += st.column_text(0) + " " + st.column_text(1) + ": " + st.column_text(2) + "\n";
  return out;
}

TEST(Schema, FreshDatabaseGetsEveryTableAndTrigger) {
  TempDir dir;
  const std::string path = dir.file("d4gr.db");
  { Store store = Store::open(path); }
  Database db(path, OpenMode::read_write);
  EXPECT_EQ(schema_version(db), latest_schema_version());
  for (const char* table : {"sessions", "events", "tokens", "token_users", "schema_migrations"}) {
    Statement st(db, "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = ?1");
    st.bind_text(1, table);
    ASSERT_TRUE(st.step());
    EXPECT_EQ(st.column_int64(0), 1) << table;
  }
  for (const char* trigger : {"events_no_update", "events_no_delete"}) {
    Statement st(db, "SELECT count(*) FROM sqlite_master WHERE type = 'trigger' AND name = ?1");
    st.bind_text(1, trigger);
    ASSERT_TRUE(st.step());
    EXPECT_EQ(st.column_int64(0), 1) << trigger;
  }
  EXPECT_EQ(db.query_int64("SELECT count(*) FROM schema_migrations"),
            static_cast<std::int64_t>(migrations().size()));
}

TEST(Schema, ReopeningAnUpToDateDatabaseIsANoOp) {
  TempDir dir;
  const std::string path = dir.file("d4gr.db");
  { Store store = Store::open(path); }
  std::string before;
  std::int64_t version_counter_before = 0;
  {
    Database db(path, OpenMode::read_write);
    before = schema_text(db);
    version_counter_before = db.query_int64("PRAGMA schema_version");  // bumps on any DDL
    EXPECT_EQ(migrate(db), 0);
  }
  { Store store = Store::open(path); }
  Database db(path, OpenMode::read_write);
  EXPECT_EQ(schema_text(db), before);
  EXPECT_EQ(db.query_int64("PRAGMA schema_version"), version_counter_before);
  EXPECT_EQ(db.query_int64("SELECT count(*) FROM schema_migrations"),
            static_cast<std::int64_t>(migrations().size()));
}

TEST(Schema, MigratesAFileFromVersionZero) {
  TempDir dir;
  const std::string path = dir.file("raw.db");
  Database db(path);
  EXPECT_EQ(schema_version(db), 0);
  EXPECT_EQ(migrate(db), static_cast<int>(migrations().size()));
  EXPECT_EQ(schema_version(db), latest_schema_version());
}

TEST(Schema, AVersionOneDatabaseMigratesAndKeepsItsRows) {
  TempDir dir;
  const std::string path = dir.file("d4gr.db");
  {
    // The file as a d4gr of schema version 1 left it, with rows in every table.
    Database db(path);
    ASSERT_EQ(migrate_to(db, 1), 1);
    ASSERT_EQ(schema_version(db), 1);
    db.exec(
        "INSERT INTO sessions (id, user_id, domain, policy, seed, sensor_reliability, status, "
        "created_at_ms, ended_at_ms, last_seq, config) VALUES "
        "('s1', 'u1', 'kitchen', 'd4gr', 7, 0.8, 'open', 100, NULL, 2, '{\"k\":1}'),"
        "('s2', 'u2', 'blocks', 'random', 8, NULL, 'ended', 200, 300, 0, '{}');"
        "INSERT INTO events (session_id, seq, time_ms, kind, payload) VALUES "
        "('s1', 1, 110, 'sensor', '{\"a\":1}'), ('s1', 2, 120, 'question', '{}');"
        "INSERT INTO tokens (id, hash, scope, created_at_ms, revoked_at_ms, label) VALUES "
        "('t1', '" + std::string(64, 'a') + "', 'device', 5, NULL, 'phone');"
        "INSERT INTO token_users (token_id, user_id) VALUES ('t1', 'u1');");
  }
  Store store = Store::open(path);
  EXPECT_EQ(store.info().schema_version, latest_schema_version());
  const auto s1 = store.get_session("s1");
  ASSERT_TRUE(s1.has_value());
  EXPECT_EQ(s1->user_id, "u1");
  EXPECT_EQ(s1->domain, "kitchen");
  EXPECT_EQ(s1->seed, 7);
  EXPECT_EQ(s1->sensor_reliability, 0.8);
  EXPECT_EQ(s1->last_seq, 2);
  EXPECT_EQ(s1->config, "{\"k\":1}");
  EXPECT_EQ(s1->domain_sha256, std::nullopt);  // old rows: unknown document
  const auto s2 = store.get_session("s2");
  ASSERT_TRUE(s2.has_value());
  EXPECT_EQ(s2->status, SessionStatus::ended);
  EXPECT_EQ(s2->ended_at_ms, 300);
  const auto events = store.all_events("s1");
  ASSERT_EQ(events.size(), 2U);
  EXPECT_EQ(events[1], (EventRecord{2, 120, "question", "{}"}));
  const auto token = store.find_token_by_hash(std::string(64, 'a'));
  ASSERT_TRUE(token.has_value());
  EXPECT_EQ(token->user_ids, std::vector<std::string>{"u1"});
  // The migrated file takes the new column and table, and appends go on after seq 2.
  const std::string document = "{}";
  ASSERT_TRUE(store.put_domain_document("kitchen", sha256_hex(document), document, 1).ok());
  AppendRequest request{"s1", {{3, 130, "sensor", "{}"}}, {}};
  EXPECT_TRUE(store.append_sync(request).ok());
  store.stop();
  Database db(path, OpenMode::read_write);
  EXPECT_EQ(db.query_int64("SELECT count(*) FROM schema_migrations"), latest_schema_version());
  EXPECT_EQ(store.get_session("s1")->owner_id, std::nullopt);  // old rows: nobody owns them
  EXPECT_EQ(db.query_text("SELECT name FROM schema_migrations WHERE version = 2"),
            std::string(migrations()[1].name));
}

TEST(Schema, NewerDatabaseIsRefused) {
  TempDir dir;
  const std::string path = dir.file("d4gr.db");
  { Store store = Store::open(path); }
  {
    Database db(path, OpenMode::read_write);
    db.exec("PRAGMA user_version = 99");
  }
  try {
    Store store = Store::open(path);
    FAIL() << "a database from a newer version was opened";
  } catch (const StorageError& error) {
    EXPECT_EQ(error.code(), errc::schema_too_new);
    EXPECT_NE(std::string(error.what()).find("99"), std::string::npos) << error.what();
  }
  Database db(path, OpenMode::read_write);
  EXPECT_EQ(schema_version(db), 99);  // left untouched
}

TEST(Schema, StoreRunsWithTheRequiredPragmas) {
  TempDir dir;
  Store store = Store::open(dir.file("d4gr.db"));
  const StoreInfo info = store.info();
  EXPECT_EQ(info.journal_mode, "wal");
  EXPECT_EQ(info.synchronous, 2);  // FULL
  EXPECT_TRUE(info.foreign_keys);
  EXPECT_EQ(info.busy_timeout_ms, 5000);
  EXPECT_EQ(info.schema_version, latest_schema_version());

  StoreOptions options;
  options.busy_timeout = std::chrono::milliseconds(1234);
  Store other = Store::open(dir.file("other.db"), options);
  EXPECT_EQ(other.info().busy_timeout_ms, 1234);
}

class Seeded : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = dir_.file("d4gr.db");
    Store store = Store::open(path_);
    SessionRecord s;
    s.id = "s1";
    s.user_id = "u1";
    s.domain = "kitchen";
    s.policy = "d4gr";
    ASSERT_TRUE(store.create_session(s).ok());
    AppendRequest request{"s1", {{1, 10, "sensor", "{\"a\":1}"}, {2, 11, "question", "{}"}}, {}};
    ASSERT_TRUE(store.append_sync(request).ok());
  }

  TempDir dir_;
  std::string path_;
};

TEST_F(Seeded, EventsCannotBeUpdated) {
  Database db(path_, OpenMode::read_write);
  try {
    db.exec("UPDATE events SET payload = 'tampered' WHERE session_id = 's1'");
    FAIL() << "UPDATE on events succeeded";
  } catch (const StorageError& error) {
    EXPECT_NE(std::string(error.what()).find("append-only"), std::string::npos) << error.what();
  }
  EXPECT_EQ(db.query_int64("SELECT count(*) FROM events WHERE payload = 'tampered'"), 0);
}

TEST_F(Seeded, EventsCannotBeDeleted) {
  Database db(path_, OpenMode::read_write);
  EXPECT_THROW(db.exec("DELETE FROM events WHERE seq = 1"), StorageError);
  EXPECT_THROW(db.exec("DELETE FROM events"), StorageError);
  EXPECT_EQ(db.query_int64("SELECT count(*) FROM events"), 2);
}

TEST_F(Seeded, ForeignKeysAreEnforced) {
  Database db(path_, OpenMode::read_write);
  db.exec("PRAGMA foreign_keys = ON");
  try {
    db.exec("INSERT INTO events (session_id, seq, time_ms, kind, payload) VALUES ('nope', 1, 0, 'x', '')");
    FAIL() << "an event for an unknown session was inserted";
  } catch (const StorageError& error) {
    EXPECT_EQ(error.sqlite_code(), SQLITE_CONSTRAINT_FOREIGNKEY) << error.what();
  }
  try {
    db.exec("DELETE FROM sessions WHERE id = 's1'");  // has events: RESTRICT
    FAIL() << "a session with events was deleted";
  } catch (const StorageError& error) {
    // SQLite reports RESTRICT as SQLITE_CONSTRAINT_TRIGGER, "FOREIGN KEY constraint failed".
    EXPECT_EQ(error.sqlite_code() & 0xff, SQLITE_CONSTRAINT) << error.what();
    EXPECT_NE(std::string(error.what()).find("FOREIGN KEY"), std::string::npos) << error.what();
  }
  EXPECT_EQ(db.query_int64("SELECT count(*) FROM sessions"), 1);
}

TEST(Sqlite, ErrorsCarryTheSqliteCodeAndTheSql) {
  TempDir dir;
  Database db(dir.file("x.db"));
  try {
    Statement st(db, "SELECT nonsense FROM nowhere");
    FAIL() << "bad SQL prepared";
  } catch (const StorageError& error) {
    EXPECT_EQ(error.sqlite_code(), SQLITE_ERROR);
    EXPECT_EQ(error.code(), errc::io_error);
    EXPECT_NE(std::string(error.what()).find("nowhere"), std::string::npos) << error.what();
  }
}

TEST(Sqlite, CachedStatementsReportErrorsThroughAMovedDatabase) {
  TempDir dir;
  Database original(dir.file("x.db"));
  original.exec("CREATE TABLE t (x INTEGER UNIQUE); INSERT INTO t VALUES (1)");
  original.cached("INSERT INTO t VALUES (1)");  // prepared and cached before the move
  Database moved(std::move(original));
  try {
    moved.cached("INSERT INTO t VALUES (1)")->run();
    FAIL() << "a duplicate was inserted";
  } catch (const StorageError& error) {
    // The connection's own message, not the bare code text of a moved-from shell.
    EXPECT_NE(std::string(error.what()).find("UNIQUE constraint failed: t.x"), std::string::npos)
        << error.what();
    EXPECT_EQ(error.code(), errc::already_exists);
  }
}

TEST(Sqlite, TransactionRollsBackUnlessCommitted) {
  TempDir dir;
  Database db(dir.file("x.db"));
  db.exec("CREATE TABLE t (x INTEGER)");
  {
    Transaction tx(db);
    db.exec("INSERT INTO t VALUES (1)");
  }
  EXPECT_EQ(db.query_int64("SELECT count(*) FROM t"), 0);
  {
    Transaction tx(db);
    db.exec("INSERT INTO t VALUES (1)");
    {
      Savepoint sp(db, "inner");
      db.exec("INSERT INTO t VALUES (2)");
    }  // rolled back to the savepoint only
    tx.commit();
  }
  EXPECT_EQ(db.query_int64("SELECT count(*) FROM t"), 1);
  EXPECT_FALSE(db.in_transaction());
}

}  // namespace
}  // namespace d4gr::storage
