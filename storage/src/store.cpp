#include "d4gr/storage/store.hpp"

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <thread>
#include <mutex>
#include <condition_variable>
#include <filesystem>
#include <map>
#include <set>
#include <utility>

#include "d4gr/storage/reader_pool.hpp"
#include "d4gr/storage/schema.hpp"
#include "d4gr/storage/sha256.hpp"
#include "d4gr/storage/sqlite.hpp"

namespace d4gr::storage {

namespace {

constexpr const char* session_columns =
    "id, user_id, domain, policy, seed, sensor_reliability, status, created_at_ms, ended_at_ms, "
    "last_seq, config, domain_sha256";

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
  return s;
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

bool is_sha256_hex(const std::string& hash) {
  return hash.size() == 64 && std::all_of(hash.begin(), hash.end(), [](char c) {
           return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
         });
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

struct Store::Impl {
  Impl(std::string path_in, const StoreOptions& options_in, Database db, OpenedAs opened)
      : path(std::move(path_in)),
        options(options_in),
        readers(path, options.reader_connections, options.busy_timeout, opened.reader_mode),
        writer(std::move(db),
               WriterOptions{options.queue_capacity, options.max_batch, options.probe_interval,
                             options.min_free_bytes},
               std::move(opened.read_only_reason),
               opened.immutable ? ConnectionFactory{}
                                : ConnectionFactory{[p = path, t = options.busy_timeout] {
                                    return open_write_connection(p, t);
                                  }}) {
    // Started after the writer so its first connection never sees a half-open store.
    if (!opened.immutable) {
      checkpointer.emplace(path, options.busy_timeout, std::chrono::milliseconds(250));
    }
  }
  ~Impl() { writer.stop(); }  // drain and join the writer before the checkpointer goes

  std::int64_t clamp_limit(std::int64_t limit) const {
    return std::clamp<std::int64_t>(limit, 0, std::max<std::int64_t>(options.max_page, 0));
  }

  std::string path;
  StoreOptions options;
  mutable ReaderPool readers;
  Writer writer;
  std::optional<Checkpointer> checkpointer;  // destroyed (joined) before the writer
};

Store Store::open(const std::string& path, StoreOptions options) {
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
    return Store(std::make_unique<Impl>(path, options, std::move(db), std::move(opened)));
  }

  // Refuse a newer database before touching it in any way (even switching to WAL).
  if (const int found = schema_version(db); found > latest_schema_version()) {
    migrate(db);  // throws errc::schema_too_new with the explanation
  }
  configure_write_connection(db, path);
  migrate(db);
  return Store(std::make_unique<Impl>(path, options, std::move(db), std::move(opened)));
}

Store::Store(std::unique_ptr<Impl> impl) noexcept : impl_(std::move(impl)) {}
Store::Store(Store&& other) noexcept = default;
Store& Store::operator=(Store&& other) noexcept = default;
Store::~Store() = default;

// ---- sessions -------------------------------------------------------------------

Status Store::create_session(const SessionRecord& session) {
  if (session.id.empty()) return {errc::invalid_argument, "session id is empty"};
  if (session.user_id.empty()) return {errc::invalid_argument, "session user_id is empty"};
  if (session.status != SessionStatus::open || session.ended_at_ms || session.last_seq != 0) {
    return {errc::invalid_argument,
            "a new session must be open, with last_seq 0 and no ended_at_ms"};
  }
  if (session.domain_sha256 && !is_sha256_hex(*session.domain_sha256)) {
    return {errc::invalid_argument, "domain_sha256 must be 64 lower-case hex characters"};
  }
  return impl_->writer.write([&](Database& db) -> Status {
    try {
      auto insert = db.cached(
          "INSERT INTO sessions (id, user_id, domain, policy, seed, sensor_reliability, status, "
          "created_at_ms, ended_at_ms, last_seq, config, domain_sha256) "
          "VALUES (?1, ?2, ?3, ?4, ?5, ?6, 'open', ?7, NULL, 0, ?8, ?9)");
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

Status Store::end_session(const std::string& id, std::int64_t ended_at_ms) {
  return impl_->writer.write([&](Database& db) -> Status {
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

std::optional<SessionRecord> Store::get_session(const std::string& id) const {
  auto lease = impl_->readers.acquire();
  auto select =
      lease.db().cached(std::string("SELECT ") + session_columns + " FROM sessions WHERE id = ?1");
  select->bind_text(1, id);
  if (!select->step()) return std::nullopt;
  return read_session(*select);
}

std::vector<SessionRecord> Store::list_sessions(const SessionFilter& filter) const {
  if (filter.user_ids && filter.user_ids->empty()) return {};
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

  auto lease = impl_->readers.acquire();
  Statement select(lease.db(), sql);  // not cached: the IN list varies
  int index = 1;
  if (filter.user_ids) {
    for (const std::string& user : *filter.user_ids) select.bind_text(index++, user);
  }
  if (filter.status) select.bind_text(status_index, to_string(*filter.status));
  select.bind_int64(limit_index, impl_->clamp_limit(filter.limit));
  select.bind_int64(offset_index, std::max<std::int64_t>(filter.offset, 0));
  std::vector<SessionRecord> out;
  while (select.step()) out.push_back(read_session(select));
  return out;
}

std::int64_t Store::count_open_sessions_for_user(const std::string& user_id) const {
  auto lease = impl_->readers.acquire();
  auto count =
      lease.db().cached("SELECT count(*) FROM sessions WHERE user_id = ?1 AND status = 'open'");
  count->bind_text(1, user_id);
  return count->step() ? count->column_int64(0) : 0;
}

std::vector<SessionRecord> Store::open_sessions() const {
  auto lease = impl_->readers.acquire();
  auto select = lease.db().cached(std::string("SELECT ") + session_columns +
                                  " FROM sessions WHERE status = 'open' ORDER BY created_at_ms, id");
  std::vector<SessionRecord> out;
  while (select->step()) out.push_back(read_session(*select));
  return out;
}

// ---- the dialogue history ---------------------------------------------------------

Status Store::append(AppendRequest request, AppendCallback on_durable) {
  return impl_->writer.append(std::move(request), std::move(on_durable));
}

Status Store::append_sync(AppendRequest request) {
  return impl_->writer.append_sync(std::move(request));
}

std::vector<EventRecord> Store::history(const std::string& session_id, std::int64_t after_seq,
                                        std::int64_t limit) const {
  auto lease = impl_->readers.acquire();
  auto select = lease.db().cached(
      "SELECT seq, time_ms, kind, payload FROM events "
      "WHERE session_id = ?1 AND seq > ?2 ORDER BY seq LIMIT ?3");
  select->bind_text(1, session_id).bind_int64(2, after_seq).bind_int64(3, impl_->clamp_limit(limit));
  std::vector<EventRecord> out;
  while (select->step()) out.push_back(read_event(*select));
  return out;
}

std::vector<EventRecord> Store::all_events(const std::string& session_id) const {
  auto lease = impl_->readers.acquire();
  auto select = lease.db().cached(
      "SELECT seq, time_ms, kind, payload FROM events WHERE session_id = ?1 ORDER BY seq");
  select->bind_text(1, session_id);
  std::vector<EventRecord> out;
  while (select->step()) out.push_back(read_event(*select));
  return out;
}

// ---- tokens -----------------------------------------------------------------------

Status Store::create_token(const TokenRecord& token) {
  if (token.id.empty()) return {errc::invalid_argument, "token id is empty"};
  if (!is_sha256_hex(token.hash)) {
    return {errc::invalid_argument, "token hash must be 64 lower-case hex characters (SHA-256)"};
  }
  const std::set<std::string> users(token.user_ids.begin(), token.user_ids.end());
  if (users.count(std::string()) != 0) return {errc::invalid_argument, "empty user id"};
  switch (token.scope) {
    case TokenScope::admin:
      if (!users.empty()) return {errc::invalid_argument, "an admin token has no users"};
      break;
    case TokenScope::device:
      if (users.size() != 1) {
        return {errc::invalid_argument, "a device token has exactly one user, got " +
                                            std::to_string(users.size())};
      }
      break;
    case TokenScope::caregiver:
      break;
  }
  return impl_->writer.write([&](Database& db) -> Status {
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

std::optional<TokenRecord> Store::find_token_by_hash(const std::string& hash) const {
  auto lease = impl_->readers.acquire();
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

std::vector<TokenRecord> Store::list_tokens() const {
  auto lease = impl_->readers.acquire();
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

Status Store::revoke_token(const std::string& id, std::int64_t revoked_at_ms) {
  return impl_->writer.write([&](Database& db) -> Status {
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

Status Store::put_domain_document(const std::string& name, const std::string& sha256,
                                  const std::string& document, std::int64_t created_at_ms) {
  if (name.empty()) return {errc::invalid_argument, "domain name is empty"};
  if (!is_sha256_hex(sha256)) {
    return {errc::invalid_argument, "domain sha256 must be 64 lower-case hex characters"};
  }
  // Content addressing is only worth something if the address is the content's.
  if (const std::string actual = sha256_hex(document); actual != sha256) {
    return {errc::invalid_argument,
            "domain sha256 " + sha256 + " is not the SHA-256 of the document (" + actual + ")"};
  }
  return impl_->writer.write([&](Database& db) -> Status {
    auto insert = db.cached(
        "INSERT INTO domain_documents (sha256, name, document, created_at_ms) "
        "VALUES (?1, ?2, ?3, ?4) ON CONFLICT (sha256) DO NOTHING");
    insert->bind_text(1, sha256).bind_text(2, name).bind_text(3, document).bind_int64(4, created_at_ms);
    insert->run();
    return {};
  });
}

std::optional<std::string> Store::get_domain_document(const std::string& sha256) const {
  auto lease = impl_->readers.acquire();
  auto select = lease.db().cached("SELECT document FROM domain_documents WHERE sha256 = ?1");
  select->bind_text(1, sha256);
  if (!select->step()) return std::nullopt;
  return select->column_text(0);
}

// ---- operations -------------------------------------------------------------------

Status Store::backup_to(const std::string& path) const {
  const std::filesystem::path target(path);
  const std::filesystem::path partial(path + ".partial");
  std::error_code ignored;
  try {
    std::filesystem::remove(partial, ignored);
    std::filesystem::remove(path + ".partial-journal", ignored);
    {
      auto lease = impl_->readers.acquire();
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

Status Store::checkpoint() {
  return impl_->writer.exclusive([](Database& db) -> Status {
    int log_frames = 0;
    int checkpointed = 0;
    const int rc = sqlite3_wal_checkpoint_v2(db.handle(), nullptr, SQLITE_CHECKPOINT_TRUNCATE,
                                             &log_frames, &checkpointed);
    if (rc == SQLITE_OK) return {};
    const errc code = errc_from_sqlite_write(rc);
    return {code, std::string("wal_checkpoint(TRUNCATE): ") + sqlite3_errmsg(db.handle())};
  });
}

WriterStats Store::writer_stats() const { return impl_->writer.stats(); }

StoreHealth Store::health() const { return impl_->writer.health(); }

StoreInfo Store::info() const {
  return impl_->writer.exclusive([this](Database& db) {
    StoreInfo info;
    info.path = impl_->path;
    info.schema_version = schema_version(db);
    info.journal_mode = db.query_text("PRAGMA journal_mode");
    info.synchronous = static_cast<int>(db.query_int64("PRAGMA synchronous"));
    info.foreign_keys = db.query_int64("PRAGMA foreign_keys") != 0;
    info.busy_timeout_ms = db.query_int64("PRAGMA busy_timeout");
    return info;
  });
}

void Store::stop() { impl_->writer.stop(); }

}  // namespace d4gr::storage
