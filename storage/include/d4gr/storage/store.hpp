// d4gr/storage/store.hpp — the storage room's public face: d4gr's durable state.
//
// One SQLite file holds the sessions, every session's append-only dialogue history
// (events), and the hashed bearer tokens. The product rule it serves: every input and
// output of a session is appended, in order, with a sequence number, BEFORE it is
// acknowledged, and a restarted server restores the open sessions by replaying their
// events (open_sessions() + all_events()).
//
// Threads. A Store is safe to use from any number of threads. Writes of events go
// through one writer thread with group commit (writer.hpp): append() never blocks the
// caller; its callback fires on the writer thread once the events are durable
// (journal_mode=WAL, synchronous=FULL: a committed transaction survives a crash or a
// power cut). The rare synchronous writes (sessions, tokens) share the same write
// connection. Reads use a small pool of their own connections and see the last
// committed state, concurrently with the writer.
//
// Errors. Writes return a Status (error.hpp). Reads return values and throw
// StorageError only when SQLite itself fails. open() throws StorageError: a file that
// cannot be opened, or whose schema is newer than this build (errc::schema_too_new).
//
// Time. Every timestamp comes from the caller (milliseconds since the Unix epoch).
//
// Lifetime. stop() (also run by the destructor) drains the queue — everything accepted
// is committed and called back — and joins the writer thread. On a graceful shutdown
// the server then calls checkpoint() to fold the WAL into the main file.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "d4gr/storage/error.hpp"
#include "d4gr/storage/records.hpp"
#include "d4gr/storage/writer.hpp"

namespace d4gr::storage {

struct StoreOptions {
  std::chrono::milliseconds busy_timeout{5000};  // PRAGMA busy_timeout on every connection
  std::size_t queue_capacity = 4096;  // append requests waiting; beyond this: errc::busy
  std::size_t max_batch = 512;        // requests per group transaction (1 = no grouping)
  std::size_t reader_connections = 2;
  std::int64_t max_page = 1000;  // upper bound for list_sessions / history limits
};

// What the open database actually runs with (for /readyz, logs and tests).
struct StoreInfo {
  std::string path;
  int schema_version = 0;
  std::string journal_mode;    // "wal"
  int synchronous = 0;         // 2 = FULL
  bool foreign_keys = false;   // on the write connection
  std::int64_t busy_timeout_ms = 0;
};

class Store {
 public:
  // Opens (creating if missing) the database at `path`, sets the pragmas, applies the
  // pending migrations and starts the writer. Throws StorageError.
  static Store open(const std::string& path, StoreOptions options = {});

  Store(Store&& other) noexcept;
  Store& operator=(Store&& other) noexcept;
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;
  ~Store();

  // ---- sessions ----
  // Inserts a new session. It must be open with last_seq 0 and no ended_at_ms.
  // already_exists on a duplicate id; invalid_argument on an empty id / user_id.
  Status create_session(const SessionRecord& session);
  // Ends the session now (does not wait for queued appends; to end a session in order
  // with its last events, set AppendRequest::end_at_ms instead). not_found /
  // session_ended (already ended; the first ended_at_ms is kept).
  Status end_session(const std::string& id, std::int64_t ended_at_ms);
  std::optional<SessionRecord> get_session(const std::string& id) const;
  std::vector<SessionRecord> list_sessions(const SessionFilter& filter) const;
  std::int64_t count_open_sessions_for_user(const std::string& user_id) const;
  // Every open session, ordered by (created_at_ms, id): what to restore on start.
  std::vector<SessionRecord> open_sessions() const;

  // ---- the dialogue history ----
  // Queues events for durable append (see writer.hpp). Returns ok when accepted — then
  // `on_durable` runs exactly once on the writer thread, after commit or failure — or
  // busy (queue full) / stopped / bad_sequence / invalid_argument, and then it never runs.
  Status append(AppendRequest request, AppendCallback on_durable);
  // Blocks until the request is durable (or failed). For tests and tools.
  Status append_sync(AppendRequest request);
  // Events with seq > after_seq, ascending, at most `limit` (clamped to max_page).
  // Empty for an unknown session.
  std::vector<EventRecord> history(const std::string& session_id, std::int64_t after_seq,
                                   std::int64_t limit) const;
  // The whole history, ascending: the replay that restores a session.
  std::vector<EventRecord> all_events(const std::string& session_id) const;

  // ---- tokens ----
  // Inserts a token and its users in one transaction. `hash` must be 64 lower-case hex
  // characters (sha256_hex of the secret). admin: no users; device: exactly one;
  // caregiver: any number. already_exists on a duplicate id or hash.
  Status create_token(const TokenRecord& token);
  // The token with this hash, with its users; revoked tokens are returned too (check
  // revoked()). std::nullopt when unknown.
  std::optional<TokenRecord> find_token_by_hash(const std::string& hash) const;
  std::vector<TokenRecord> list_tokens() const;
  // Marks the token revoked; revoking again is ok and keeps the first time. not_found.
  Status revoke_token(const std::string& id, std::int64_t revoked_at_ms);

  // ---- operations ----
  // Writes a consistent copy of the live database to `path` with the SQLite online
  // backup API (the server keeps running). The copy is written beside `path` and
  // renamed over it when complete, so `path` is never a half-written file.
  Status backup_to(const std::string& path) const;
  // PRAGMA wal_checkpoint(TRUNCATE): copies the WAL into the main file and empties it.
  // busy when readers or writers kept it from completing.
  Status checkpoint();
  WriterStats writer_stats() const;
  StoreInfo info() const;
  // Drains and stops the writer (see Lifetime above). Reads keep working afterwards.
  void stop();

 private:
  struct Impl;
  explicit Store(std::unique_ptr<Impl> impl) noexcept;

  std::unique_ptr<Impl> impl_;
};

}  // namespace d4gr::storage
