// The SQLite backend: one file, WAL, synchronous=FULL, one write connection (the
// Writer's) and a small pool of read connections. See store.hpp for the guarantees.
#include <fcntl.h>
#include <sqlite3.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <filesystem>
#include <functional>
#include <map>
#include <mutex>
#include <set>
#include <thread>
#include <utility>

#include "backend.hpp"
#include "d4gr/storage/reader_pool.hpp"
#include "d4gr/storage/schema.hpp"
#include "d4gr/storage/sqlite.hpp"

namespace d4gr::storage::detail {

namespace {

SessionRecord read_session(const Statement& row) {
  SessionRecord s;
  s.id = row.column_text(0);
  s.user_id = row.column_text(1);
  s.domain = row.column_text(2);
  s.policy = row.column_text(3);
  s.seed = row.column_int64(4);
  s.sensor_reliability = row.column_optional_double(5);
  s.status = parse_session_status(row.column_text(6)).value_or(SessionStatus::open);
  s.created_at_ms = row.column_int64(7);
  s.ended_at_ms = row.column_optional_int64(8);
  s.last_seq = row.column_int64(9);
  s.config = row.column_text(10);
  if (!row.column_is_null(11)) s.domain_sha256 = row.column_text(11);
  if (!row.column_is_null(12)) s.owner_id = row.column_text(12);
  return s;
}

// The database's clock in milliseconds since the Unix epoch: leases are compared on it.
constexpr const char* db_now_ms = "CAST((julianday('now') - 2440587.5) * 86400000.0 AS INTEGER)";

ReplicaRecord read_replica(const Statement& row) {
  ReplicaRecord r;
  r.id = row.column_text(0);
  r.address = row.column_text(1);
  r.instance = row.column_text(2);
  r.started_at_ms = row.column_int64(3);
  r.heartbeat_at_ms = row.column_int64(4);
  r.lease_until_ms = row.column_int64(5);
  r.live = row.column_int64(6) != 0;
  return r;
}

EventRecord read_event(const Statement& row) {
  return EventRecord{row.column_int64(0), row.column_int64(1), row.column_text(2),
                     row.column_text(3)};
}

TokenRecord read_token(const Statement& row) {
  TokenRecord t;
  t.id = row.column_text(0);
  t.hash = row.column_text(1);
  t.scope = parse_token_scope(row.column_text(2)).value_or(TokenScope::device);
  t.created_at_ms = row.column_int64(3);
  t.revoked_at_ms = row.column_optional_int64(4);
  t.label = row.column_text(5);
  return t;
}

// Makes a rename durable: fsync the directory that holds the new name.
void sync_directory(const std::filesystem::path& file) {
  std::filesystem::path dir = file.parent_path();
  if (dir.empty()) dir = ".";
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;  // best effort: the data itself was synced by SQLite
  ::fsync(fd);
  ::close(fd);
}

// Bytes an unprivileged writer may still use on the database's file system; nullopt when
// unknown (then the probe does not wait for space, it just tries).
std::optional<std::uint64_t> available_bytes(const std::string& database_path) {
  std::filesystem::path dir = std::filesystem::path(database_path).parent_path();
  if (dir.empty()) dir = ".";
  struct statvfs fs {};
  if (::statvfs(dir.c_str(), &fs) != 0) return std::nullopt;
  return static_cast<std::uint64_t>(fs.f_bavail) * static_cast<std::uint64_t>(fs.f_frsize);
}

// Opens a fresh, configured write connection to the same file; used by the probe when
// the current one is read-only. Throws StorageError.
using ConnectionFactory = std::function<Database()>;

// The writer's connection: BEGIN IMMEDIATE groups, a savepoint per request.
class SqliteWriteConnection final : public WriteConnection {
 public:
  SqliteWriteConnection(Database db, std::uint64_t min_free_bytes, ConnectionFactory reopen)
      : db_(std::move(db)), min_free_bytes_(min_free_bytes), reopen_(std::move(reopen)) {}

  Database& db() noexcept { return db_; }

  void begin() override { db_.cached("BEGIN IMMEDIATE")->run(); }
  void commit() override { db_.cached("COMMIT")->run(); }

  // SQLite ends some transactions itself on SQLITE_FULL / IOERR, not all.
  void settle() noexcept override {
    if (!db_.in_transaction()) return;
    try {
      db_.exec("ROLLBACK");
    } catch (const StorageError&) {
      // Still in a transaction: the next BEGIN fails and the probe tries again later.
    }
  }

  Status apply_in_savepoint(const AppendRequest& request) override {
    try {
      Savepoint savepoint(db_, "append_request");
      Status status = apply(request);
      if (status.ok()) {
        savepoint.release();
      } else {
        savepoint.rollback();
      }
      return status;
    } catch (const StorageError& error) {
      // SQLite may abandon the whole transaction after some errors (I/O, out of memory);
      // then the group cannot go on and must be retried request by request.
      if (!db_.in_transaction()) throw;
      return error.to_write_status();
    }
  }

  void probe() override {
    if (db_.read_only() && reopen_) {
      Database fresh = reopen_();
      if (fresh.read_only()) {
        throw StorageError(errc::unavailable, SQLITE_READONLY,
                           "database '" + db_.path() + "' still opens read-only");
      }
      db_ = std::move(fresh);
    }
    const auto available = available_bytes(db_.path());
    if (available && *available < min_free_bytes_) {
      throw StorageError(errc::unavailable, SQLITE_FULL,
                         "only " + std::to_string(*available) + " bytes free beside '" +
                             db_.path() + "', waiting for " + std::to_string(min_free_bytes_));
    }
    Transaction tx(db_, Transaction::Mode::immediate);
    db_.cached(
           "INSERT INTO write_probe (id, writes) VALUES (1, 1) "
           "ON CONFLICT (id) DO UPDATE SET writes = writes + 1")
        ->run();
    tx.commit();
  }

 private:
  Status apply(const AppendRequest& request) {
    std::int64_t last_seq = 0;
    {
      auto session = db_.cached("SELECT status, last_seq, owner_id FROM sessions WHERE id = ?1");
      session->bind_text(1, request.session_id);
      if (!session->step()) {
        return {errc::not_found, "unknown session '" + request.session_id + "'"};
      }
      if (session->column_text(0) != "open") {
        return {errc::session_ended, "session '" + request.session_id + "' is ended"};
      }
      if (request.owner_id &&
          (session->column_is_null(2) || session->column_text(2) != *request.owner_id)) {
        return {errc::not_owner, "session '" + request.session_id + "' is not owned by replica '" +
                                     *request.owner_id + "'"};
      }
      last_seq = session->column_int64(1);
    }
    if (!request.events.empty() && request.events.front().seq != last_seq + 1) {
      return {errc::bad_sequence, "session '" + request.session_id + "': expected seq " +
                                      std::to_string(last_seq + 1) + ", got " +
                                      std::to_string(request.events.front().seq)};
    }
    for (const EventRecord& event : request.events) {
      auto insert = db_.cached(
          "INSERT INTO events (session_id, seq, time_ms, kind, payload) VALUES (?1, ?2, ?3, ?4, ?5)");
      insert->bind_text(1, request.session_id)
          .bind_int64(2, event.seq)
          .bind_int64(3, event.time_ms)
          .bind_text(4, event.kind)
          .bind_text(5, event.payload);
      insert->run();
    }
    const std::int64_t new_last = request.events.empty() ? last_seq : request.events.back().seq;
    if (request.end_at_ms) {
      auto update = db_.cached(
          "UPDATE sessions SET last_seq = ?2, status = 'ended', ended_at_ms = ?3 WHERE id = ?1");
      update->bind_text(1, request.session_id).bind_int64(2, new_last).bind_int64(3, *request.end_at_ms);
      update->run();
    } else {
      auto update = db_.cached("UPDATE sessions SET last_seq = ?2 WHERE id = ?1");
      update->bind_text(1, request.session_id).bind_int64(2, new_last);
      update->run();
    }
    return {};
  }

  Database db_;
  std::uint64_t min_free_bytes_;
  ConnectionFactory reopen_;
};

// Moves WAL pages into the database file from its own connection, so the
// writer's commits never pay for a checkpoint (SQLite's automatic checkpoint,
// switched off on the write connection, would run inside a commit and stall
// every request queued behind it). PASSIVE: never waits for readers or the writer.
class Checkpointer {
 public:
  Checkpointer(const std::string& path, std::chrono::milliseconds busy_timeout, std::chrono::milliseconds interval)
      : path_(path), busy_timeout_(busy_timeout), interval_(interval) {
    thread_ = std::thread([this] { run(); });
  }
  ~Checkpointer() {
    {
      std::lock_guard lock(mutex_);
      stopping_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }
  Checkpointer(const Checkpointer&) = delete;
  Checkpointer& operator=(const Checkpointer&) = delete;

 private:
  void run() {
    std::unique_lock lock(mutex_);
    while (!cv_.wait_for(lock, interval_, [this] { return stopping_; })) {
      lock.unlock();
      checkpoint_once();
      lock.lock();
    }
  }

  // Best effort: a failure (full disk, read-only file) only delays the next checkpoint.
  void checkpoint_once() noexcept {
    try {
      // A connection SQLite opened read-only (the file was not writable then) can never
      // checkpoint; open it again, since the store may have become writable since.
      if (!db_ || db_->read_only()) {
        db_.reset();
        db_.emplace(path_, OpenMode::read_write);
        db_->set_busy_timeout(busy_timeout_);
      }
      int frames = 0, done = 0;
      sqlite3_wal_checkpoint_v2(db_->handle(), nullptr, SQLITE_CHECKPOINT_PASSIVE, &frames, &done);
    } catch (const StorageError&) {
      db_.reset();
    }
  }

  std::string path_;
  std::chrono::milliseconds busy_timeout_;
  std::chrono::milliseconds interval_;
  std::optional<Database> db_;  // used by the checkpointer thread only
  std::mutex mutex_;
  std::condition_variable cv_;
  bool stopping_ = false;
  std::thread thread_;
};

bool on_read_only_file_system(const std::string& path) {
  std::filesystem::path dir = std::filesystem::path(path).parent_path();
  if (dir.empty()) dir = ".";
  struct statvfs fs {};
  return ::statvfs(dir.c_str(), &fs) == 0 && (fs.f_flag & ST_RDONLY) != 0;
}

// Pragmas of the write connection; the file must already be in (or switch to) WAL.
void configure_write_connection(Database& db, const std::string& path) {
  const std::string journal_mode = db.query_text("PRAGMA journal_mode = WAL");
  if (journal_mode != "wal") {
    throw StorageError(errc::io_error, 0,
                       "cannot use WAL journal mode on '" + path + "' (got '" + journal_mode +
                           "'); d4gr needs a database file on a local file system");
  }
  db.exec("PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON; PRAGMA wal_autocheckpoint = 0;");
}

// The probe's way back from a read-only start (writer.hpp): a fresh write connection.
Database open_write_connection(const std::string& path, std::chrono::milliseconds busy_timeout) {
  Database db(path, OpenMode::read_write);
  db.set_busy_timeout(busy_timeout);
  if (!db.read_only()) configure_write_connection(db, path);
  return db;
}

// How Store::open found the file.
struct OpenedAs {
  OpenMode reader_mode = OpenMode::read_write;
  std::optional<std::string> read_only_reason;  // set: the store starts unwritable
  bool immutable = false;                        // read-only for good (no checkpointer)
};

}  // namespace

class SqliteBackend final : public Backend {
 public:
  SqliteBackend(std::string path, const StoreOptions& options, Database db, OpenedAs opened)
      // `path` is copied, not moved: the lambda below captures it too, and the order in
      // which the arguments are evaluated is unspecified.
      : SqliteBackend(path, options,
                      std::make_unique<SqliteWriteConnection>(
                          std::move(db), options.min_free_bytes,
                          opened.immutable ? ConnectionFactory{}
                                           : ConnectionFactory{[p = path, t = options.busy_timeout] {
                                               return open_write_connection(p, t);
                                             }}),
                      std::move(opened)) {}
  ~SqliteBackend() override { writer_.stop(); }  // drain and join before the checkpointer goes

  Status create_session(const SessionRecord& session) override;
  Status end_session(const std::string& id, std::int64_t ended_at_ms) override;
  std::optional<SessionRecord> get_session(const std::string& id) override;
  std::vector<SessionRecord> list_sessions(const SessionFilter& filter) override;
  std::int64_t count_open_sessions_for_user(const std::string& user_id) override;
  std::vector<SessionRecord> open_sessions() override;
  Writer& writer() override { return writer_; }
  std::vector<EventRecord> history(const std::string& session_id, std::int64_t after_seq,
                                   std::int64_t limit) override;
  std::vector<EventRecord> all_events(const std::string& session_id) override;
  Status create_token(const TokenRecord& token, const std::set<std::string>& users) override;
  std::optional<TokenRecord> find_token_by_hash(const std::string& hash) override;
  std::vector<TokenRecord> list_tokens() override;
  Status revoke_token(const std::string& id, std::int64_t revoked_at_ms) override;
  Status put_domain_document(const std::string& name, const std::string& sha256,
                             const std::string& document, std::int64_t created_at_ms) override;
  std::optional<std::string> get_domain_document(const std::string& sha256) override;
  Status register_replica(const ReplicaRecord& replica, std::int64_t lease_ms) override;
  Status renew_replica(const std::string& id, const std::string& instance, std::int64_t lease_ms) override;
  Status retire_replica(const std::string& id, const std::string& instance) override;
  std::vector<ReplicaRecord> replicas() override;
  std::optional<SessionOwner> session_owner(const std::string& id) override;
  Status claim_session(const std::string& id, const std::string& replica_id) override;
  std::vector<std::string> owned_sessions(const std::string& replica_id) override;
  Status backup_to(const std::string& path) override;
  Status checkpoint() override;
  StoreInfo info() override;
  void stop() override { writer_.stop(); }

 private:
  SqliteBackend(std::string path, const StoreOptions& options,
                std::unique_ptr<SqliteWriteConnection> connection, OpenedAs opened)
      : path_(std::move(path)),
        readers_(path_, options.reader_connections, options.busy_timeout, opened.reader_mode),
        conn_(connection.get()),
        writer_(std::move(connection),
                WriterOptions{options.queue_capacity, options.max_batch, options.probe_interval},
                std::move(opened.read_only_reason)) {
    // Started after the writer so its first connection never sees a half-open store.
    if (!opened.immutable) {
      checkpointer_.emplace(path_, options.busy_timeout, std::chrono::milliseconds(250));
    }
  }

  std::string path_;
  ReaderPool readers_;
  SqliteWriteConnection* conn_;  // owned by writer_; used under writer_.write / exclusive
  Writer writer_;
  std::optional<Checkpointer> checkpointer_;  // destroyed (joined) before the writer
};

std::unique_ptr<Backend> open_sqlite(const std::string& path, const StoreOptions& options) {
  // On a read-only file system a WAL database without its -shm file cannot be read
  // normally (SQLITE_CANTOPEN), only as immutable — which would silently ignore frames
  // still in a -wal file, so immutable is used only when there are none.
  const bool read_only_fs = on_read_only_file_system(path);
  std::error_code ec;
  const auto wal_size = std::filesystem::file_size(path + "-wal", ec);
  const bool wal_has_frames = !ec && wal_size > 0;
  if (read_only_fs && !std::filesystem::exists(path, ec)) {
    throw StorageError(errc::unavailable, SQLITE_CANTOPEN,
                       "cannot create database '" + path + "': the file system is read-only");
  }
  OpenedAs opened;
  opened.immutable = read_only_fs && !wal_has_frames;
  if (opened.immutable) opened.reader_mode = OpenMode::read_only_immutable;

  Database db(path, opened.immutable ? OpenMode::read_only_immutable : OpenMode::read_write_create);
  db.set_busy_timeout(options.busy_timeout);

  if (db.read_only()) {
    const std::string why =
        read_only_fs ? "'" + path + "' is on a read-only file system"
                     : "'" + path + "' cannot be opened for writing (file mode or attributes)";
    int found = 0;
    try {
      found = schema_version(db);
    } catch (const StorageError& error) {
      throw StorageError(error.code(), error.sqlite_code(),
                         "database '" + path + "' is read-only (" + why +
                             ") and cannot be read: " + error.what());
    }
    if (found > latest_schema_version()) migrate(db);  // throws schema_too_new
    if (found < latest_schema_version()) {
      throw StorageError(errc::unavailable, SQLITE_READONLY,
                         "database '" + path + "' is read-only (" + why +
                             ") and needs schema migrations from version " +
                             std::to_string(found) + " to " +
                             std::to_string(latest_schema_version()) +
                             ", which cannot be applied; make it writable and restart d4gr");
    }
    db.exec("PRAGMA foreign_keys = ON");
    opened.read_only_reason =
        "database is read-only: " + why +
        (opened.immutable ? "; restart d4gr once it is writable" : "; retrying");
    return std::make_unique<SqliteBackend>(path, options, std::move(db), std::move(opened));
  }

  // Refuse a newer database before touching it in any way (even switching to WAL).
  if (const int found = schema_version(db); found > latest_schema_version()) {
    migrate(db);  // throws errc::schema_too_new with the explanation
  }
  configure_write_connection(db, path);
  migrate(db);
  return std::make_unique<SqliteBackend>(path, options, std::move(db), std::move(opened));
}

Status SqliteBackend::create_session(const SessionRecord& session) {
  return writer_.write([&]() -> Status {
    Database& db = conn_->db();
    try {
      auto insert = db.cached(
          "INSERT INTO sessions (id, user_id, domain, policy, seed, sensor_reliability, status, "
          "created_at_ms, ended_at_ms, last_seq, config, domain_sha256, owner_id) "
          "VALUES (?1, ?2, ?3, ?4, ?5, ?6, 'open', ?7, NULL, 0, ?8, ?9, ?10)");
      insert->bind_text(1, session.id)
          .bind_text(2, session.user_id)
          .bind_text(3, session.domain)
          .bind_text(4, session.policy)
          .bind_int64(5, session.seed)
          .bind_optional_double(6, session.sensor_reliability)
          .bind_int64(7, session.created_at_ms)
          .bind_text(8, session.config);
      if (session.domain_sha256) {
        insert->bind_text(9, *session.domain_sha256);
      } else {
        insert->bind_null(9);
      }
      if (session.owner_id) {
        insert->bind_text(10, *session.owner_id);
      } else {
        insert->bind_null(10);
      }
      insert->run();
      return {};
    } catch (const StorageError& error) {
      if (error.code() == errc::already_exists) {
        return {errc::already_exists, "session '" + session.id + "' already exists"};
      }
      if (error.code() == errc::not_found) {  // the domain_sha256 foreign key
        return {errc::not_found, "domain document " + session.domain_sha256.value_or("") +
                                     " is not stored (put_domain_document first)"};
      }
      throw;
    }
  });
}

Status SqliteBackend::end_session(const std::string& id, std::int64_t ended_at_ms) {
  return writer_.write([&]() -> Status {
    Database& db = conn_->db();
    {
      auto update = db.cached(
          "UPDATE sessions SET status = 'ended', ended_at_ms = ?2 "
          "WHERE id = ?1 AND status = 'open'");
      update->bind_text(1, id).bind_int64(2, ended_at_ms);
      update->run();
    }
    if (db.changes() == 1) return {};
    auto exists = db.cached("SELECT 1 FROM sessions WHERE id = ?1");
    exists->bind_text(1, id);
    if (exists->step()) return {errc::session_ended, "session '" + id + "' is already ended"};
    return {errc::not_found, "unknown session '" + id + "'"};
  });
}

std::optional<SessionRecord> SqliteBackend::get_session(const std::string& id) {
  auto lease = readers_.acquire();
  auto select =
      lease.db().cached(std::string("SELECT ") + session_columns + " FROM sessions WHERE id = ?1");
  select->bind_text(1, id);
  if (!select->step()) return std::nullopt;
  return read_session(*select);
}

std::vector<SessionRecord> SqliteBackend::list_sessions(const SessionFilter& filter) {
  std::string sql = std::string("SELECT ") + session_columns + " FROM sessions";
  std::vector<std::string> conditions;
  int next = 1;
  if (filter.user_ids) {
    std::string in = "user_id IN (";
    for (std::size_t i = 0; i < filter.user_ids->size(); ++i) {
      in += (i == 0 ? "?" : ", ?") + std::to_string(next++);
    }
    conditions.push_back(in + ")");
  }
  const int status_index = next;
  if (filter.status) conditions.push_back("status = ?" + std::to_string(next++));
  for (std::size_t i = 0; i < conditions.size(); ++i) {
    sql += (i == 0 ? " WHERE " : " AND ") + conditions[i];
  }
  const int limit_index = next++;
  const int offset_index = next++;
  sql += " ORDER BY created_at_ms, id LIMIT ?" + std::to_string(limit_index) + " OFFSET ?" +
         std::to_string(offset_index);

  auto lease = readers_.acquire();
  Statement select(lease.db(), sql);  // not cached: the IN list varies
  int index = 1;
  if (filter.user_ids) {
    for (const std::string& user : *filter.user_ids) select.bind_text(index++, user);
  }
  if (filter.status) select.bind_text(status_index, to_string(*filter.status));
  select.bind_int64(limit_index, filter.limit);
  select.bind_int64(offset_index, filter.offset);
  std::vector<SessionRecord> out;
  while (select.step()) out.push_back(read_session(select));
  return out;
}

std::int64_t SqliteBackend::count_open_sessions_for_user(const std::string& user_id) {
  auto lease = readers_.acquire();
  auto count =
      lease.db().cached("SELECT count(*) FROM sessions WHERE user_id = ?1 AND status = 'open'");
  count->bind_text(1, user_id);
  return count->step() ? count->column_int64(0) : 0;
}

std::vector<SessionRecord> SqliteBackend::open_sessions() {
  auto lease = readers_.acquire();
  auto select = lease.db().cached(std::string("SELECT ") + session_columns +
                                  " FROM sessions WHERE status = 'open' ORDER BY created_at_ms, id");
  std::vector<SessionRecord> out;
  while (select->step()) out.push_back(read_session(*select));
  return out;
}

// ---- the dialogue history ---------------------------------------------------------

std::vector<EventRecord> SqliteBackend::history(const std::string& session_id, std::int64_t after_seq,
                                        std::int64_t limit) {
  auto lease = readers_.acquire();
  auto select = lease.db().cached(
      "SELECT seq, time_ms, kind, payload FROM events "
      "WHERE session_id = ?1 AND seq > ?2 ORDER BY seq LIMIT ?3");
  select->bind_text(1, session_id).bind_int64(2, after_seq).bind_int64(3, limit);
  std::vector<EventRecord> out;
  while (select->step()) out.push_back(read_event(*select));
  return out;
}

std::vector<EventRecord> SqliteBackend::all_events(const std::string& session_id) {
  auto lease = readers_.acquire();
  auto select = lease.db().cached(
      "SELECT seq, time_ms, kind, payload FROM events WHERE session_id = ?1 ORDER BY seq");
  select->bind_text(1, session_id);
  std::vector<EventRecord> out;
  while (select->step()) out.push_back(read_event(*select));
  return out;
}

// ---- tokens -----------------------------------------------------------------------

Status SqliteBackend::create_token(const TokenRecord& token, const std::set<std::string>& users) {
  return writer_.write([&]() -> Status {
    Database& db = conn_->db();
    try {
      Transaction tx(db, Transaction::Mode::immediate);
      {
        auto insert = db.cached(
            "INSERT INTO tokens (id, hash, scope, created_at_ms, revoked_at_ms, label) "
            "VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
        insert->bind_text(1, token.id)
            .bind_text(2, token.hash)
            .bind_text(3, to_string(token.scope))
            .bind_int64(4, token.created_at_ms)
            .bind_optional_int64(5, token.revoked_at_ms)
            .bind_text(6, token.label);
        insert->run();
      }
      for (const std::string& user : users) {
        auto insert = db.cached("INSERT INTO token_users (token_id, user_id) VALUES (?1, ?2)");
        insert->bind_text(1, token.id).bind_text(2, user);
        insert->run();
      }
      tx.commit();
      return {};
    } catch (const StorageError& error) {
      if (error.code() == errc::already_exists) {
        return {errc::already_exists, "a token with id '" + token.id + "' or this hash exists"};
      }
      throw;
    }
  });
}

std::optional<TokenRecord> SqliteBackend::find_token_by_hash(const std::string& hash) {
  auto lease = readers_.acquire();
  Database& db = lease.db();
  Transaction snapshot(db, Transaction::Mode::deferred);  // token and users from one snapshot
  std::optional<TokenRecord> token;
  {
    auto select = db.cached(
        "SELECT id, hash, scope, created_at_ms, revoked_at_ms, label FROM tokens WHERE hash = ?1");
    select->bind_text(1, hash);
    if (!select->step()) return std::nullopt;
    token = read_token(*select);
  }
  auto users = db.cached("SELECT user_id FROM token_users WHERE token_id = ?1 ORDER BY user_id");
  users->bind_text(1, token->id);
  while (users->step()) token->user_ids.push_back(users->column_text(0));
  return token;
}

std::vector<TokenRecord> SqliteBackend::list_tokens() {
  auto lease = readers_.acquire();
  Database& db = lease.db();
  Transaction snapshot(db, Transaction::Mode::deferred);
  std::vector<TokenRecord> out;
  std::map<std::string, std::size_t> index;
  {
    auto select = db.cached(
        "SELECT id, hash, scope, created_at_ms, revoked_at_ms, label FROM tokens "
        "ORDER BY created_at_ms, id");
    while (select->step()) {
      index.emplace(select->column_text(0), out.size());
      out.push_back(read_token(*select));
    }
  }
  auto users = db.cached("SELECT token_id, user_id FROM token_users ORDER BY token_id, user_id");
  while (users->step()) {
    if (auto it = index.find(users->column_text(0)); it != index.end()) {
      out[it->second].user_ids.push_back(users->column_text(1));
    }
  }
  return out;
}

Status SqliteBackend::revoke_token(const std::string& id, std::int64_t revoked_at_ms) {
  return writer_.write([&]() -> Status {
    Database& db = conn_->db();
    {
      auto update = db.cached(
          "UPDATE tokens SET revoked_at_ms = ?2 WHERE id = ?1 AND revoked_at_ms IS NULL");
      update->bind_text(1, id).bind_int64(2, revoked_at_ms);
      update->run();
    }
    if (db.changes() == 1) return {};
    auto exists = db.cached("SELECT 1 FROM tokens WHERE id = ?1");
    exists->bind_text(1, id);
    if (exists->step()) return {};  // already revoked: keep the first time
    return {errc::not_found, "unknown token '" + id + "'"};
  });
}

// ---- domain documents ---------------------------------------------------------------

// ---- replicas and ownership ----

Status SqliteBackend::register_replica(const ReplicaRecord& replica, std::int64_t lease_ms) {
  return writer_.write([&]() -> Status {
    Database& db = conn_->db();
    auto upsert = db.cached(std::string(
        "INSERT INTO replicas (id, address, instance, started_at_ms, heartbeat_at_ms, lease_until_ms) "
        "VALUES (?1, ?2, ?3, ?4, ") + db_now_ms + ", " + db_now_ms + " + ?5) "
        "ON CONFLICT (id) DO UPDATE SET address = excluded.address, instance = excluded.instance, "
        "started_at_ms = excluded.started_at_ms, heartbeat_at_ms = excluded.heartbeat_at_ms, "
        "lease_until_ms = excluded.lease_until_ms");
    upsert->bind_text(1, replica.id)
        .bind_text(2, replica.address)
        .bind_text(3, replica.instance)
        .bind_int64(4, replica.started_at_ms)
        .bind_int64(5, lease_ms);
    upsert->run();
    return {};
  });
}

Status SqliteBackend::renew_replica(const std::string& id, const std::string& instance, std::int64_t lease_ms) {
  return writer_.write([&]() -> Status {
    Database& db = conn_->db();
    {
      auto update = db.cached(std::string("UPDATE replicas SET heartbeat_at_ms = ") + db_now_ms +
                              ", lease_until_ms = " + db_now_ms + " + ?3 WHERE id = ?1 AND instance = ?2");
      update->bind_text(1, id).bind_text(2, instance).bind_int64(3, lease_ms);
      update->run();
    }
    if (db.changes() == 1) return {};
    auto exists = db.cached("SELECT 1 FROM replicas WHERE id = ?1");
    exists->bind_text(1, id);
    if (exists->step()) return {errc::not_owner, "replica '" + id + "' was registered by another process"};
    return {errc::not_found, "replica '" + id + "' is not registered"};
  });
}

Status SqliteBackend::retire_replica(const std::string& id, const std::string& instance) {
  return writer_.write([&]() -> Status {
    Database& db = conn_->db();
    Transaction tx(db, Transaction::Mode::immediate);
    {
      auto mine = db.cached("SELECT 1 FROM replicas WHERE id = ?1 AND instance = ?2");
      mine->bind_text(1, id).bind_text(2, instance);
      if (!mine->step()) return {errc::not_owner, "replica '" + id + "' is registered by another process"};
    }
    auto release = db.cached("UPDATE sessions SET owner_id = NULL WHERE owner_id = ?1 AND status = 'open'");
    release->bind_text(1, id);
    release->run();
    auto end = db.cached(std::string("UPDATE replicas SET lease_until_ms = ") + db_now_ms + " WHERE id = ?1");
    end->bind_text(1, id);
    end->run();
    tx.commit();
    return {};
  });
}

std::vector<ReplicaRecord> SqliteBackend::replicas() {
  auto lease = readers_.acquire();
  auto select = lease.db().cached(std::string(
      "SELECT id, address, instance, started_at_ms, heartbeat_at_ms, lease_until_ms, lease_until_ms > ") +
      db_now_ms + " FROM replicas ORDER BY id");
  std::vector<ReplicaRecord> out;
  while (select->step()) out.push_back(read_replica(*select));
  return out;
}

std::optional<SessionOwner> SqliteBackend::session_owner(const std::string& id) {
  auto lease = readers_.acquire();
  auto select = lease.db().cached(std::string(
      "SELECT s.status, s.owner_id, coalesce(r.address, ''), coalesce(r.lease_until_ms > ") + db_now_ms +
      ", 0) FROM sessions s LEFT JOIN replicas r ON r.id = s.owner_id WHERE s.id = ?1");
  select->bind_text(1, id);
  if (!select->step()) return std::nullopt;
  SessionOwner o;
  o.status = parse_session_status(select->column_text(0)).value_or(SessionStatus::open);
  if (!select->column_is_null(1)) o.owner_id = select->column_text(1);
  o.owner_address = select->column_text(2);
  o.owner_live = select->column_int64(3) != 0;
  return o;
}

Status SqliteBackend::claim_session(const std::string& id, const std::string& replica_id) {
  return writer_.write([&]() -> Status {
    Database& db = conn_->db();
    {
      // One statement: of two replicas racing for an orphan, exactly one changes the row.
      auto claim = db.cached(std::string(
          "UPDATE sessions SET owner_id = ?2 WHERE id = ?1 AND status = 'open' AND "
          "(owner_id IS NULL OR owner_id = ?2 OR NOT EXISTS (SELECT 1 FROM replicas r "
          "WHERE r.id = sessions.owner_id AND r.lease_until_ms > ") + db_now_ms + "))");
      claim->bind_text(1, id).bind_text(2, replica_id);
      claim->run();
    }
    if (db.changes() == 1) return {};
    auto why = db.cached("SELECT status, owner_id FROM sessions WHERE id = ?1");
    why->bind_text(1, id);
    if (!why->step()) return {errc::not_found, "unknown session '" + id + "'"};
    if (why->column_text(0) != "open") return {errc::session_ended, "session '" + id + "' is ended"};
    return {errc::not_owner, "session '" + id + "' is owned by live replica '" +
                                 (why->column_is_null(1) ? std::string() : why->column_text(1)) + "'"};
  });
}

std::vector<std::string> SqliteBackend::owned_sessions(const std::string& replica_id) {
  auto lease = readers_.acquire();
  auto select = lease.db().cached("SELECT id FROM sessions WHERE owner_id = ?1 AND status = 'open' ORDER BY id");
  select->bind_text(1, replica_id);
  std::vector<std::string> out;
  while (select->step()) out.push_back(select->column_text(0));
  return out;
}

Status SqliteBackend::put_domain_document(const std::string& name, const std::string& sha256,
                                          const std::string& document, std::int64_t created_at_ms) {
  return writer_.write([&]() -> Status {
    Database& db = conn_->db();
    auto insert = db.cached(
        "INSERT INTO domain_documents (sha256, name, document, created_at_ms) "
        "VALUES (?1, ?2, ?3, ?4) ON CONFLICT (sha256) DO NOTHING");
    insert->bind_text(1, sha256).bind_text(2, name).bind_text(3, document).bind_int64(4, created_at_ms);
    insert->run();
    return {};
  });
}

std::optional<std::string> SqliteBackend::get_domain_document(const std::string& sha256) {
  auto lease = readers_.acquire();
  auto select = lease.db().cached("SELECT document FROM domain_documents WHERE sha256 = ?1");
  select->bind_text(1, sha256);
  if (!select->step()) return std::nullopt;
  return select->column_text(0);
}

// ---- operations -------------------------------------------------------------------

Status SqliteBackend::backup_to(const std::string& path) {
  const std::filesystem::path target(path);
  const std::filesystem::path partial(path + ".partial");
  std::error_code ignored;
  try {
    std::filesystem::remove(partial, ignored);
    std::filesystem::remove(path + ".partial-journal", ignored);
    {
      auto lease = readers_.acquire();
      Database destination(partial.string(), OpenMode::read_write_create);
      sqlite3_backup* backup =
          sqlite3_backup_init(destination.handle(), "main", lease.db().handle(), "main");
      if (backup == nullptr) {
        destination.fail(sqlite3_extended_errcode(destination.handle()), "starting backup");
      }
      // One step copies every page under one read snapshot of the source, so the
      // copy is consistent even while the writer keeps committing (WAL).
      const int step_rc = sqlite3_backup_step(backup, -1);
      const int finish_rc = sqlite3_backup_finish(backup);
      if (step_rc != SQLITE_DONE) destination.fail(step_rc, "copying pages to " + partial.string());
      if (finish_rc != SQLITE_OK) destination.fail(finish_rc, "finishing backup");
      // The destination connection writes with a rollback journal and syncs on commit,
      // so closing it leaves one self-contained file. (Its header is copied from the
      // source and so says WAL; that needs no -wal file to be complete.)
    }
    std::filesystem::rename(partial, target);
    sync_directory(target);
    return {};
  } catch (const StorageError& error) {
    std::filesystem::remove(partial, ignored);
    return error.to_status();
  } catch (const std::filesystem::filesystem_error& error) {
    std::filesystem::remove(partial, ignored);
    return {errc::io_error, std::string("backup to '") + path + "': " + error.what()};
  }
}

Status SqliteBackend::checkpoint() {
  return writer_.exclusive([this]() -> Status {
    Database& db = conn_->db();
    int log_frames = 0;
    int checkpointed = 0;
    const int rc = sqlite3_wal_checkpoint_v2(db.handle(), nullptr, SQLITE_CHECKPOINT_TRUNCATE,
                                             &log_frames, &checkpointed);
    if (rc == SQLITE_OK) return {};
    const errc code = errc_from_sqlite_write(rc);
    return {code, std::string("wal_checkpoint(TRUNCATE): ") + sqlite3_errmsg(db.handle())};
  });
}

StoreInfo SqliteBackend::info() {
  return writer_.exclusive([this]() {
    Database& db = conn_->db();
    StoreInfo info;
    info.backend = "sqlite";
    info.path = path_;
    info.schema_version = schema_version(db);
    info.journal_mode = db.query_text("PRAGMA journal_mode");
    info.synchronous = static_cast<int>(db.query_int64("PRAGMA synchronous"));
    info.foreign_keys = db.query_int64("PRAGMA foreign_keys") != 0;
    info.busy_timeout_ms = db.query_int64("PRAGMA busy_timeout");
    return info;
  });
}

}  // namespace d4gr::storage::detail
