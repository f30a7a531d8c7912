// d4gr/storage/store.hpp — the storage room's public face: d4gr's durable state.
//
// One database holds the sessions, every session's append-only dialogue history
// (events), the hashed bearer tokens and the domain documents. The product rule it
// serves: every input and output of a session is appended, in order, with a sequence
// number, BEFORE it is acknowledged, and a restarted server restores the open sessions
// by replaying their events (open_sessions() + all_events()).
//
// Two backends, one semantics, chosen by the location given to open():
//   a path                       SQLite, embedded (the default): one file, WAL,
//                                synchronous=FULL.
//   postgresql://... postgres:// PostgreSQL through libpq: a libpq connection URL, e.g.
//                                postgresql://d4gr@db.example:5432/d4gr?sslmode=require
//                                (the tables live in the first schema of search_path:
//                                ...?options=-csearch_path%3Dd4gr). COMMIT returns once
//                                PostgreSQL has flushed it (fsync, synchronous_commit;
//                                the store turns synchronous_commit=off back on).
// Both: seq exactly last_seq+1.. (the events PRIMARY KEY (session_id, seq) is the last
// guard), group commit through one writer, the callback only after COMMIT, versioned
// migrations, health() and the probe. What differs: backup_to() and the WAL
// checkpoint() are SQLite's (see below); on PostgreSQL a lost connection or a read-only
// server (a standby, default_transaction_read_only) is a fault like a full disk, and
// reads throw StorageError (unavailable) while the server cannot be reached.
//
// Threads. A Store is safe to use from any number of threads. Writes of events go
// through one writer thread with group commit (writer.hpp): append() never blocks the
// caller; its callback fires on the writer thread once the events are durable
// (journal_mode=WAL, synchronous=FULL: a committed transaction survives a crash or a
// power cut). The rare synchronous writes (sessions, tokens) share the same write
// connection. Reads use a small pool of their own connections and see the last
// committed state, concurrently with the writer. (SQLite: the durable guarantee is
// journal_mode=WAL + synchronous=FULL; PostgreSQL: the server's WAL flush at COMMIT.)
//
// Errors. Writes return a Status (error.hpp). Reads return values and throw
// StorageError only when the database itself fails. open() throws StorageError: a file
// that cannot be opened, a PostgreSQL server that cannot be reached (unavailable), or a
// schema newer than this build (errc::schema_too_new).
//
// Faults. A full disk, a read-only file or file system, a failing write or fsync is a
// state, not a bug: the write that hit it fails with errc::unavailable (the server
// answers 503 storage_unavailable with Retry-After) and health() turns not writable.
// While so, every write (append, create_session, tokens, domain documents, end_session)
// fails fast with unavailable — append() RETURNS it and its callback never runs — and a
// background probe on the writer thread tries a tiny real write every probe_interval
// once min_free_bytes are free (SQLite) or after reconnecting (PostgreSQL); when it
// commits, health() is writable again and writes resume by themselves. Reads keep working throughout. No request is ever acknowledged
// (ok) unless its transaction committed; a failed COMMIT is rolled back and every request
// in it is called back with the failure. See writer.hpp for the details.
//
// Read-only at open. A database that opens only read-only (a read-only mount, a
// read-only file; on PostgreSQL a standby or a read-only default) with the current
// schema opens anyway: reads work, health() is not
// writable ("database is read-only: ..."). If migrations are pending, open() throws
// StorageError (unavailable, "... is read-only ... needs schema migrations ..."). On a
// read-only file system the store stays read-only until restart (the file is read as
// immutable); a read-only file on a writable file system is probed like any fault.
//
// Domain versions. put_domain_document() stores a domain document content-addressed by
// its SHA-256; a session records the one it started with (SessionRecord::domain_sha256),
// so a restored session replays against exactly that text via get_domain_document().
//
// Replicas and ownership (schema version 3). Several d4gr-server processes may share one
// PostgreSQL database; each registers a `replicas` row whose lease it renews by heartbeat.
// An open session has at most one owner (sessions.owner_id), the only replica that may
// append to it: an AppendRequest with owner_id set is applied only while that replica
// owns the session, checked under the session row's lock, so after a takeover the old
// owner's appends fail with not_owner (and the log's (session_id, seq) key stays the last
// guard). claim_session() makes the caller the owner when nobody owns the session, it
// already does, or the owner's lease ran out — one conditional UPDATE, so of two replicas
// racing for an orphan exactly one wins. Lease times are the database's clock, so
// replicas need not agree on the time; a replica keeps its own, earlier deadline (the
// server's replica service) and stops writing before its lease can run out. The SQLite
// backend implements the same tables and rules for its single process.
//
// Time. Every other timestamp comes from the caller (milliseconds since the Unix epoch).
//
// Lifetime. stop() (also run by the destructor) drains the queue — everything accepted
// is committed and called back — and joins the writer thread. On a graceful shutdown
// the server then calls checkpoint() to fold the WAL into the main file (SQLite; a
// no-op on PostgreSQL, which checkpoints by itself).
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
  // SQLite: PRAGMA busy_timeout on every connection. PostgreSQL: lock_timeout of the
  // write connection (a lock held elsewhere, e.g. another process appending).
  std::chrono::milliseconds busy_timeout{5000};
  std::size_t queue_capacity = 4096;  // append requests waiting; beyond this: errc::busy
  std::size_t max_batch = 512;        // requests per group transaction (1 = no grouping)
  std::size_t reader_connections = 2;
  std::int64_t max_page = 1000;  // upper bound for list_sessions / history limits
  // While unwritable: the probe's period, and the free space it waits for first
  // (hysteresis, so a still-full disk does not flap between writable and not).
  std::chrono::milliseconds probe_interval{500};
  std::uint64_t min_free_bytes = 1024 * 1024;  // SQLite only (statvfs beside the file)
};

// What the open database actually runs with (for /readyz, logs and tests).
struct StoreInfo {
  std::string backend;         // "sqlite" or "postgresql"
  std::string path;            // the file, or the URL with any password as ***
  int schema_version = 0;
  std::string journal_mode;    // "wal"; PostgreSQL: "postgresql"
  // 2 = FULL. PostgreSQL: 2 when fsync is on and synchronous_commit is not off.
  int synchronous = 0;
  bool foreign_keys = false;   // on the write connection (always on PostgreSQL)
  std::int64_t busy_timeout_ms = 0;  // PostgreSQL: the write connection's lock_timeout
  int server_version = 0;      // PostgreSQL's server_version_num, e.g. 150018; 0 on SQLite
};

class Store {
 public:
  // Opens the database at `location` — a file path (SQLite, created if missing) or a
  // postgresql:// / postgres:// URL (the database must exist; the tables are created) —
  // configures it, applies the pending migrations and starts the writer. Throws
  // StorageError.
  static Store open(const std::string& location, StoreOptions options = {});

  Store(Store&& other) noexcept;
  Store& operator=(Store&& other) noexcept;
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;
  ~Store();

  // ---- sessions ----
  // Inserts a new session. It must be open with last_seq 0 and no ended_at_ms.
  // already_exists on a duplicate id; invalid_argument on an empty id / user_id or a
  // malformed domain_sha256; not_found when domain_sha256 names no stored document.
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
  // `on_durable` runs exactly once on the writer thread, after commit or failure (which
  // may be unavailable) — or busy (queue full) / unavailable (the store cannot write now)
  // / stopped / bad_sequence / invalid_argument, and then it never runs.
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

  // ---- domain documents ----
  // Stores a domain document under its content address. `sha256` must be sha256_hex(
  // document) (sha256.hpp) — checked: invalid_argument otherwise, or for an empty name.
  // Idempotent: storing the same text again is ok and keeps the first name and time.
  Status put_domain_document(const std::string& name, const std::string& sha256,
                             const std::string& document, std::int64_t created_at_ms);
  // The document text stored under `sha256`; std::nullopt when there is none.
  std::optional<std::string> get_domain_document(const std::string& sha256) const;

  // ---- replicas and ownership (see above) ----
  // Registers (or re-registers, after a restart) replica `id` with a lease of `lease`
  // from now (database clock). `instance` is random per process: a later register() with
  // the same id and another instance takes the id over, and the older process's renew()
  // fails with not_owner. invalid_argument on an empty id / instance or lease <= 0.
  Status register_replica(const std::string& id, const std::string& address,
                          const std::string& instance, std::chrono::milliseconds lease,
                          std::int64_t started_at_ms);
  // Extends the lease to `lease` from now. not_owner when another instance holds the id,
  // not_found when the row is gone (retired).
  Status renew_replica(const std::string& id, const std::string& instance,
                       std::chrono::milliseconds lease);
  // A clean stop: the replica's open sessions become ownerless (any replica may claim
  // them at once) and its lease ends now. Only this instance's row is touched.
  Status retire_replica(const std::string& id, const std::string& instance);
  // Every registered replica, by id, with `live` computed on the database's clock.
  std::vector<ReplicaRecord> replicas() const;
  // The owner of session `id` now; std::nullopt for an unknown session.
  std::optional<SessionOwner> session_owner(const std::string& id) const;
  // Makes `replica_id` the owner of open session `id` if nobody owns it, it already does,
  // or the owner's lease has run out (a takeover). ok = the caller owns it now;
  // not_owner = a live replica owns it; not_found; session_ended.
  Status claim_session(const std::string& id, const std::string& replica_id);
  // The open sessions `replica_id` owns, ascending by id.
  std::vector<std::string> owned_sessions(const std::string& replica_id) const;

  // ---- operations ----
  // Writes a consistent copy of the live database to `path` with the SQLite online
  // backup API (the server keeps running). The copy is written beside `path` and
  // renamed over it when complete, so `path` is never a half-written file.
  // PostgreSQL: errc::not_supported (back it up with pg_dump / pg_basebackup).
  Status backup_to(const std::string& path) const;
  // PRAGMA wal_checkpoint(TRUNCATE): copies the WAL into the main file and empties it.
  // busy when readers or writers kept it from completing. PostgreSQL: ok, nothing to do
  // (the server checkpoints by itself; a CHECKPOINT would need superuser rights).
  Status checkpoint();
  WriterStats writer_stats() const;
  // Whether writes are possible now, why not, and since when (thread-safe, cheap: for
  // /readyz and metrics).
  StoreHealth health() const;
  StoreInfo info() const;
  // Drains and stops the writer (see Lifetime above). Reads keep working afterwards.
  void stop();

 private:
  struct Impl;
  explicit Store(std::unique_ptr<Impl> impl) noexcept;

  std::unique_ptr<Impl> impl_;
};

}  // namespace d4gr::storage
