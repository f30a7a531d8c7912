// Storage faults are a state: a full disk or a read-only database makes writes fail with
// errc::unavailable, health() says so, reads keep working, nothing acknowledged is lost,
// and writes resume by themselves when the fault goes away. On real file systems: a small
// tmpfs that really fills up and really remounts read-only (needs root: skipped
// otherwise), and an immutable file (chattr +i) on the temp directory's file system.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <linux/fs.h>
#include <sqlite3.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <chrono>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "d4gr/storage/schema.hpp"
#include "d4gr/storage/sha256.hpp"
#include "d4gr/storage/sqlite.hpp"
#include "d4gr/storage/store.hpp"
#include "temp_dir.hpp"
#include "tmpfs.hpp"

namespace d4gr::storage {
namespace {

using test::TempDir;
using test::Tmpfs;

constexpr std::size_t mib = 1024 * 1024;

SessionRecord make_session(const std::string& id) {
  SessionRecord s;
  s.id = id;
  s.user_id = "user-" + id;
  s.domain = "kitchen";
  s.policy = "d4gr";
  s.created_at_ms = 1000;
  return s;
}

std::string payload(std::int64_t seq, std::size_t size) {
  std::string text = "{\"seq\":" + std::to_string(seq) + ",\"pad\":\"";
  text.append(size, static_cast<char>('a' + seq % 26));
  return text + "\"}";
}

AppendRequest one_event(const std::string& session, std::int64_t seq, std::size_t size = 16) {
  return {session, {{seq, 2000 + seq, "sensor", payload(seq, size)}}, {}};
}

TokenRecord make_token(const std::string& id) {
  TokenRecord t;
  t.id = id;
  t.hash = sha256_hex("secret-" + id);
  t.scope = TokenScope::admin;
  t.created_at_ms = 5;
  return t;
}

// Quick probes, and little enough free space wanted that a 4 MiB tmpfs recovers.
StoreOptions fast_probe_options() {
  StoreOptions options;
  options.probe_interval = std::chrono::milliseconds(50);
  options.min_free_bytes = 256 * 1024;
  return options;
}

// Polls (no fixed sleep decides the outcome): true as soon as `done` holds.
bool eventually(const std::function<bool()>& done,
                std::chrono::seconds timeout = std::chrono::seconds(30)) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return done();
}

// Every event of `session` is there, 1..count, with the payload it was appended with.
void expect_history(const Store& store, const std::string& session, std::int64_t count,
                    std::size_t size) {
  const std::vector<EventRecord> events = store.all_events(session);
  ASSERT_EQ(static_cast<std::int64_t>(events.size()), count) << session;
  for (std::int64_t i = 0; i < count; ++i) {
    const EventRecord& e = events[static_cast<std::size_t>(i)];
    EXPECT_EQ(e.seq, i + 1) << session;
    // The small seeding events were appended with size 16, the rest with `size`.
    if (e.payload != payload(e.seq, 16)) {
      EXPECT_EQ(e.payload, payload(e.seq, size)) << session;
    }
  }
}

TEST(StorageErrors, FaultCodesMapToUnavailableAndCorruptionStaysIoError) {
  for (int code : {SQLITE_FULL, SQLITE_READONLY, SQLITE_READONLY_DBMOVED, SQLITE_READONLY_RECOVERY,
                   SQLITE_READONLY_CANTINIT, SQLITE_READONLY_DIRECTORY, SQLITE_IOERR_WRITE,
                   SQLITE_IOERR_FSYNC, SQLITE_IOERR_DIR_FSYNC, SQLITE_IOERR_TRUNCATE,
                   SQLITE_IOERR_SHMSIZE, SQLITE_IOERR_COMMIT_ATOMIC}) {
    EXPECT_EQ(errc_from_sqlite(code), errc::unavailable) << sqlite3_errstr(code) << " " << code;
    EXPECT_EQ(errc_from_sqlite_write(code), errc::unavailable) << code;
  }
  for (int code : {SQLITE_CORRUPT, SQLITE_NOTADB, SQLITE_IOERR, SQLITE_IOERR_READ,
                   SQLITE_IOERR_SHORT_READ, SQLITE_IOERR_CORRUPTFS, SQLITE_ERROR}) {
    EXPECT_EQ(errc_from_sqlite(code), errc::io_error) << code;
  }
  // CANTOPEN is a fault only on a write (a journal or WAL that cannot be created).
  EXPECT_EQ(errc_from_sqlite(SQLITE_CANTOPEN), errc::io_error);
  EXPECT_EQ(errc_from_sqlite_write(SQLITE_CANTOPEN), errc::unavailable);
  EXPECT_EQ(StorageError(errc::io_error, SQLITE_CANTOPEN, "x").to_write_status().code(),
            errc::unavailable);
  EXPECT_EQ(StorageError(errc::already_exists, SQLITE_CONSTRAINT_UNIQUE, "x").to_write_status().code(),
            errc::already_exists);
  EXPECT_STREQ(to_string(errc::unavailable), "unavailable");
  EXPECT_EQ(make_error_code(errc::unavailable).message(), "unavailable");
}

TEST(StorageFaults, DiskFullFailsWritesKeepsReadsAndRecoversByItself) {
  Tmpfs fs(4 * mib);
  if (!fs.mounted()) GTEST_SKIP() << fs.skip_reason();
  const std::string path = fs.file("d4gr.db");
  constexpr std::size_t big = 8 * 1024;
  std::int64_t acked = 0;
  std::atomic<bool> refused_callback_ran{false};
  {
    Store store = Store::open(path, fast_probe_options());
    ASSERT_TRUE(store.health().writable);
    ASSERT_TRUE(store.create_session(make_session("s1")).ok());
    for (int i = 0; i < 5; ++i) {
      ASSERT_TRUE(store.append_sync(one_event("s1", acked + 1, big)).ok());
      ++acked;
    }

    ASSERT_GT(fs.fill("filler"), 0U);
    // The WAL may still have room it reuses; append until the disk really refuses.
    Status failure;
    for (int i = 0; i < 5000 && failure.ok(); ++i) {
      const Status st = store.append_sync(one_event("s1", acked + 1, big));
      if (st.ok()) {
        ++acked;
      } else {
        failure = st;
      }
    }
    ASSERT_FALSE(failure.ok()) << "a full disk took every append";
    EXPECT_EQ(failure.code(), errc::unavailable) << failure;

    const StoreHealth health = store.health();
    EXPECT_FALSE(health.writable);
    EXPECT_NE(health.reason.find("full"), std::string::npos) << health.reason;
    EXPECT_EQ(health.transitions, 1U);

    // While unwritable, writes fail fast: append() returns unavailable, no callback.
    const Status fast = store.append(one_event("s1", acked + 1),
                                     [&](const Status&) { refused_callback_ran = true; });
    EXPECT_EQ(fast.code(), errc::unavailable) << fast;
    EXPECT_EQ(store.create_session(make_session("s2")).code(), errc::unavailable);
    EXPECT_EQ(store.create_token(make_token("t1")).code(), errc::unavailable);
    EXPECT_EQ(store.end_session("s1", 9000).code(), errc::unavailable);
    EXPECT_GE(store.writer_stats().rejected_unavailable, 1U);

    // Reads keep working, and every acknowledged event is there.
    const auto session = store.get_session("s1");
    ASSERT_TRUE(session.has_value());
    EXPECT_EQ(session->last_seq, acked);
    EXPECT_EQ(session->status, SessionStatus::open);
    EXPECT_FALSE(store.get_session("s2").has_value());
    EXPECT_EQ(store.list_sessions({}).size(), 1U);
    EXPECT_EQ(store.history("s1", 0, 3).size(), 3U);
    expect_history(store, "s1", acked, big);

    // Space returns: the store notices by itself (no request needed) and writes resume.
    std::filesystem::remove(fs.file("filler"));
    ASSERT_TRUE(eventually([&] { return store.health().writable; }))
        << "still unwritable: " << store.health().last_probe_error;
    EXPECT_TRUE(store.health().reason.empty());
    EXPECT_GE(store.health().probes, 1U);
    const Status resumed = store.append_sync(one_event("s1", acked + 1, big));
    ASSERT_TRUE(resumed.ok()) << resumed;
    ++acked;
    EXPECT_TRUE(store.create_session(make_session("s2")).ok());
    EXPECT_TRUE(store.create_token(make_token("t1")).ok());
  }
  EXPECT_FALSE(refused_callback_ran.load());
  // Nothing acknowledged was lost, across a reopen too.
  Store reopened = Store::open(path);
  expect_history(reopened, "s1", acked, big);
  EXPECT_TRUE(reopened.get_session("s2").has_value());
}

TEST(StorageFaults, ConcurrentAppendsOnAFillingDiskAcknowledgeOnlyWhatIsDurable) {
  Tmpfs fs(4 * mib);
  if (!fs.mounted()) GTEST_SKIP() << fs.skip_reason();
  const std::string path = fs.file("d4gr.db");
  constexpr int sessions = 4;
  constexpr std::size_t size = 3000;
  std::vector<std::int64_t> acked(sessions, 0);
  {
    Store store = Store::open(path, fast_probe_options());
    for (int s = 0; s < sessions; ++s) {
      ASSERT_TRUE(store.create_session(make_session("s" + std::to_string(s))).ok());
    }
    // Most of the disk, but not all, goes to a file we can delete later; the sessions
    // fill the rest, concurrently, so groups of several requests hit the full disk.
    ASSERT_TRUE(fs.write_file("reserve", 3 * mib));
    std::vector<Status> failures(sessions);
    std::vector<std::thread> threads;
    for (int s = 0; s < sessions; ++s) {
      threads.emplace_back([&, s] {
        const std::string id = "s" + std::to_string(s);
        for (int i = 0; i < 20000; ++i) {
          // append() + callback, as the server does; a refusal is a failure too.
          const Status st = store.append_sync(one_event(id, acked[s] + 1, size));
          if (!st.ok()) {
            failures[s] = st;
            return;
          }
          ++acked[s];
        }
      });
    }
    for (auto& t : threads) t.join();
    EXPECT_FALSE(store.health().writable);
    for (int s = 0; s < sessions; ++s) {
      const std::string id = "s" + std::to_string(s);
      EXPECT_EQ(failures[s].code(), errc::unavailable) << id << ": " << failures[s];
      // Exactly the acknowledged events: none lost, none that failed.
      expect_history(store, id, acked[s], size);
      EXPECT_EQ(store.get_session(id)->last_seq, acked[s]) << id;
    }

    std::filesystem::remove(fs.file("reserve"));
    ASSERT_TRUE(eventually([&] { return store.health().writable; }))
        << "still unwritable: " << store.health().last_probe_error;
    for (int s = 0; s < sessions; ++s) {
      const std::string id = "s" + std::to_string(s);
      const Status st = store.append_sync(one_event(id, acked[s] + 1, size));
      ASSERT_TRUE(st.ok()) << id << ": " << st;
      ++acked[s];
    }
    const WriterStats stats = store.writer_stats();
    EXPECT_GE(stats.failed_transactions, 1U);
  }
  Store reopened = Store::open(path);
  for (int s = 0; s < sessions; ++s) expect_history(reopened, "s" + std::to_string(s), acked[s], size);
}

// Writes a database with a session, events, a token and a domain document, and closes it.
void seed_database(const std::string& path) {
  Store store = Store::open(path);
  const std::string document = R"({"name":"kitchen"})";
  ASSERT_TRUE(store.put_domain_document("kitchen", sha256_hex(document), document, 10).ok());
  SessionRecord s = make_session("s1");
  s.domain_sha256 = sha256_hex(document);
  ASSERT_TRUE(store.create_session(s).ok());
  for (std::int64_t seq = 1; seq <= 3; ++seq) ASSERT_TRUE(store.append_sync(one_event("s1", seq)).ok());
  ASSERT_TRUE(store.create_token(make_token("t1")).ok());
}

// Reads still answer, and every kind of write is refused with unavailable.
void expect_read_only_store(Store& store) {
  const auto session = store.get_session("s1");
  ASSERT_TRUE(session.has_value());
  EXPECT_EQ(session->last_seq, 3);
  EXPECT_EQ(session->domain_sha256, sha256_hex(R"({"name":"kitchen"})"));
  EXPECT_EQ(store.get_domain_document(*session->domain_sha256), R"({"name":"kitchen"})");
  expect_history(store, "s1", 3, 16);
  EXPECT_EQ(store.open_sessions().size(), 1U);
  EXPECT_EQ(store.list_sessions({}).size(), 1U);
  EXPECT_TRUE(store.find_token_by_hash(sha256_hex("secret-t1")).has_value());
  EXPECT_EQ(store.list_tokens().size(), 1U);

  EXPECT_EQ(store.append_sync(one_event("s1", 4)).code(), errc::unavailable);
  EXPECT_EQ(store.append(one_event("s1", 4), nullptr).code(), errc::unavailable);
  EXPECT_EQ(store.create_session(make_session("s2")).code(), errc::unavailable);
  EXPECT_EQ(store.end_session("s1", 9).code(), errc::unavailable);
  EXPECT_EQ(store.create_token(make_token("t2")).code(), errc::unavailable);
  EXPECT_EQ(store.revoke_token("t1", 9).code(), errc::unavailable);
  EXPECT_EQ(store.put_domain_document("x", sha256_hex("x"), "x", 1).code(), errc::unavailable);
}

TEST(StorageFaults, ReadOnlyMountAtStartOpensForReadingAndIsNotWritable) {
  Tmpfs fs(4 * mib);
  if (!fs.mounted()) GTEST_SKIP() << fs.skip_reason();
  const std::string path = fs.file("d4gr.db");
  seed_database(path);
  ASSERT_EQ(fs.remount(true), "");

  std::optional<Store> store;
  try {
    store.emplace(Store::open(path, fast_probe_options()));
  } catch (const StorageError& error) {
    FAIL() << "open on a read-only mount threw: " << error.what();
  }
  const StoreHealth health = store->health();
  EXPECT_FALSE(health.writable);
  EXPECT_EQ(health.reason.rfind("database is read-only: ", 0), 0U) << health.reason;
  EXPECT_NE(health.reason.find("read-only file system"), std::string::npos) << health.reason;
  expect_read_only_store(*store);
  // Probes come and go without disturbing the reads or the state.
  ASSERT_TRUE(eventually([&] { return store->health().probes >= 2; }));
  EXPECT_FALSE(store->health().writable);
  expect_read_only_store(*store);
  store->stop();
  store.reset();
  EXPECT_EQ(fs.remount(false), "");
}

TEST(StorageFaults, ReadOnlyMountWithPendingMigrationsRefusesToOpenClearly) {
  Tmpfs fs(4 * mib);
  if (!fs.mounted()) GTEST_SKIP() << fs.skip_reason();
  const std::string path = fs.file("d4gr.db");
  {
    Database db(path);
    ASSERT_EQ(migrate_to(db, 1), 1);  // as a version-1 d4gr left it
  }
  ASSERT_EQ(fs.remount(true), "");
  try {
    Store store = Store::open(path);
    FAIL() << "a read-only database with pending migrations opened";
  } catch (const StorageError& error) {
    const std::string what = error.what();
    EXPECT_EQ(error.code(), errc::unavailable) << what;
    EXPECT_NE(what.find("read-only"), std::string::npos) << what;
    EXPECT_NE(what.find("migrations from version 1 to " + std::to_string(latest_schema_version())),
              std::string::npos)
        << what;
  }
}

TEST(StorageFaults, ReadOnlyMountWithNoDatabaseRefusesToCreateOne) {
  Tmpfs fs(1 * mib);
  if (!fs.mounted()) GTEST_SKIP() << fs.skip_reason();
  ASSERT_EQ(fs.remount(true), "");
  try {
    Store store = Store::open(fs.file("d4gr.db"));
    FAIL() << "a database was created on a read-only file system";
  } catch (const StorageError& error) {
    EXPECT_NE(std::string(error.what()).find("read-only"), std::string::npos) << error.what();
  }
}

// chattr +i / -i: even root cannot open the file for writing while it is set.
bool set_immutable(const std::string& path, bool on, std::string& error) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    error = ::strerror(errno);
    return false;
  }
  int flags = 0;
  bool ok = ::ioctl(fd, FS_IOC_GETFLAGS, &flags) == 0;
  if (ok) {
    flags = on ? (flags | FS_IMMUTABLE_FL) : (flags & ~FS_IMMUTABLE_FL);
    ok = ::ioctl(fd, FS_IOC_SETFLAGS, &flags) == 0;
  }
  if (!ok) error = ::strerror(errno);
  ::close(fd);
  return ok;
}

// Clears the immutable flag however the test ends, so TempDir can remove the file.
struct ImmutableGuard {
  std::string path;
  ~ImmutableGuard() {
    std::string ignored;
    set_immutable(path, false, ignored);
  }
};

TEST(StorageFaults, ReadOnlyFileAtStartIsProbedAndRecoversWhenMadeWritable) {
  TempDir dir;
  const std::string path = dir.file("d4gr.db");
  seed_database(path);
  std::string error;
  if (!set_immutable(path, true, error)) GTEST_SKIP() << "cannot chattr +i in the temp dir: " << error;
  ImmutableGuard guard{path};

  Store store = Store::open(path, fast_probe_options());
  const StoreHealth health = store.health();
  EXPECT_FALSE(health.writable);
  EXPECT_NE(health.reason.find("cannot be opened for writing"), std::string::npos) << health.reason;
  expect_read_only_store(store);
  ASSERT_TRUE(eventually([&] { return store.health().probes >= 2; }));
  EXPECT_FALSE(store.health().writable);

  ASSERT_TRUE(set_immutable(path, false, error)) << error;
  ASSERT_TRUE(eventually([&] { return store.health().writable; }))
      << "still unwritable: " << store.health().last_probe_error;
  const Status st = store.append_sync(one_event("s1", 4));
  ASSERT_TRUE(st.ok()) << st;
  EXPECT_TRUE(store.create_session(make_session("s2")).ok());
  expect_history(store, "s1", 4, 16);
}

}  // namespace
}  // namespace d4gr::storage
