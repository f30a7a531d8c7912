// d4gr/storage/writer.hpp — the single writer with group commit, for either backend.
//
// Used by Store; the rest of d4gr calls Store::append. One Writer owns the one write
// connection (a WriteConnection: SQLite or PostgreSQL) and one thread. Callers enqueue
// AppendRequests (a batch of events for one session) into a bounded queue and return at
// once; the writer thread takes everything queued (up to max_batch requests) and applies
// it in ONE transaction:
//
//   BEGIN (IMMEDIATE on SQLite)
//     SAVEPOINT request; check + insert request 1; RELEASE (or ROLLBACK TO on failure)
//     SAVEPOINT request; check + insert request 2; RELEASE ...
//   COMMIT                       -- durable once this returns (SQLite synchronous=FULL;
//                                   PostgreSQL fsync + synchronous_commit)
//   callback(status) for each request, in queue order, on the writer thread
//
// So N concurrent sessions cost one fsync per group, not one per append, and a request
// that fails its checks (wrong seq, unknown or ended session) is rolled back alone
// without poisoning the others. If BEGIN or COMMIT itself fails, the group is retried
// one request per transaction, so only the requests that really cannot be written fail
// (not when the failure is errc::unavailable: see Faults below). A COMMIT whose outcome
// is unknown (the PostgreSQL connection died during it) fails its requests: they were
// never acknowledged, and may or may not be in the log.
//
// Faults. A write that fails with errc::unavailable (full disk, read-only database, lost
// PostgreSQL connection, standby server) turns the writer unwritable: append() and write()
// fail fast, and every probe_interval the thread calls WriteConnection::probe() — a tiny
// real write, reconnecting first when needed — until one commits; then writes resume.
//
// A full queue makes append() return errc::busy immediately: the caller's thread never
// blocks on storage (the server answers 503). Callbacks run on the writer thread and
// must be short (post to a strand); an exception thrown by a callback is swallowed.
// Never call append_sync from a callback (it would wait for itself; it is refused).
#pragma once

#include <array>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "d4gr/storage/error.hpp"
#include "d4gr/storage/records.hpp"

namespace d4gr::storage {

// Events for one session, plus the session-row update that goes with them. The writer
// sets sessions.last_seq to the last event's seq in the same transaction.
struct AppendRequest {
  std::string session_id;
  // seq must be exactly last_seq+1, last_seq+2, ... (assigned by the caller, who owns
  // the session); anything else fails the whole request with errc::bad_sequence.
  std::vector<EventRecord> events;
  // When set, the session is also ended (status 'ended', ended_at_ms) after the events,
  // atomically with them.
  std::optional<std::int64_t> end_at_ms;
  // When set, the request is fenced: it is applied only while sessions.owner_id is this
  // replica (checked under the session row's lock), else it fails with errc::not_owner.
  // A replica that lost a session to a takeover can never append to it again.
  std::optional<std::string> owner_id = std::nullopt;
};

// Called exactly once, on the writer thread, after the request's transaction committed
// (status ok: the events are durable) or after it failed (status says why).
using AppendCallback = std::function<void(const Status&)>;

// Latency of group transactions (BEGIN IMMEDIATE through durable COMMIT), in fixed
// buckets ready for a Prometheus histogram.
struct LatencyHistogram {
  static constexpr std::array<double, 11> bounds_ms{0.5, 1, 2, 5, 10, 25, 50, 100, 250, 500, 1000};
  // cumulative[i] = observations <= bounds_ms[i]; cumulative.back() = all (the +Inf bucket).
  std::array<std::uint64_t, bounds_ms.size() + 1> cumulative{};
  std::uint64_t count = 0;
  double sum_ms = 0.0;

  void observe(double ms) noexcept;
};

struct WriterStats {
  LatencyHistogram commit_latency;
  std::uint64_t transactions = 0;         // committed write transactions
  std::uint64_t failed_transactions = 0;  // BEGIN/COMMIT failures (then retried singly)
  std::uint64_t requests_committed = 0;
  std::uint64_t requests_failed = 0;
  std::uint64_t events_committed = 0;
  std::uint64_t rejected_busy = 0;  // append() calls refused because the queue was full
  std::uint64_t rejected_unavailable = 0;  // append() calls refused while unwritable
  std::size_t queue_depth = 0;
  std::size_t queue_capacity = 0;
};

struct WriterOptions {
  std::size_t queue_capacity = 4096;  // requests waiting; beyond this append() is busy
  std::size_t max_batch = 512;        // requests per group transaction (1 = no grouping)
  // While unwritable: how often the probe tries a write.
  std::chrono::milliseconds probe_interval{500};
};

// Whether the store can write now (thread-safe snapshot; Store::health()).
struct StoreHealth {
  bool writable = true;
  // Empty while writable; otherwise why not, e.g. "unavailable: database or disk is full
  // (...)" or "database is read-only: ...". It names the fault that turned the store
  // unwritable; last_probe_error says how the latest probe failed.
  std::string reason;
  std::string last_probe_error;
  // When `writable` last changed (steady clock: for "unwritable for 12 s", never stored).
  std::chrono::steady_clock::time_point since{};
  std::uint64_t probes = 0;       // probes tried since it turned unwritable
  std::uint64_t transitions = 0;  // writable -> unwritable changes since open
};

// A backend's write connection as the writer drives it. Every call is made under the
// writer's connection lock, from one thread at a time; failures throw StorageError.
class WriteConnection {
 public:
  virtual ~WriteConnection() = default;
  // Opens the group transaction.
  virtual void begin() = 0;
  // Checks and applies one request inside a savepoint of the open transaction: ok, or
  // the request's own failure with its work undone (the transaction goes on). Throws
  // StorageError when the transaction itself is lost; the group then fails or is retried.
  virtual Status apply_in_savepoint(const AppendRequest& request) = 0;
  // Commits; returns only once the transaction is durable.
  virtual void commit() = 0;
  // Rolls back whatever a failure left open, so the connection stays usable.
  virtual void settle() noexcept = 0;
  // While unwritable: reconnect or reopen if needed, check the preconditions (free
  // space), and commit one tiny real write. Throws StorageError while that fails.
  virtual void probe() = 0;
};

class Writer {
 public:
  // Takes the (configured, migrated) write connection and starts the writer thread.
  // With `unwritable_reason` set the writer starts unwritable (a read-only database at
  // open) and probes.
  Writer(std::unique_ptr<WriteConnection> connection, WriterOptions options,
         std::optional<std::string> unwritable_reason = {});
  ~Writer();  // stop()
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  // Enqueues; returns ok when accepted (the callback will run exactly once), otherwise
  // busy / stopped / bad_sequence / invalid_argument, and the callback never runs.
  Status append(AppendRequest request, AppendCallback on_done);
  // append() and wait until the request is durable or failed.
  Status append_sync(AppendRequest request);

  // Drains the queue (everything accepted is committed and called back), then joins
  // the thread. Idempotent. Later append() calls return errc::stopped.
  void stop();

  WriterStats stats() const;
  StoreHealth health() const;

  // Runs `f()` on the calling thread, serialised with the group transactions: the
  // backend's own use of its write connection (connection state, checkpoints; for
  // writes use write()).
  template <class F>
  decltype(auto) exclusive(F&& f) {
    std::lock_guard lock(db_mutex_);
    return std::forward<F>(f)();
  }

  // A synchronous write (sessions, tokens, domain documents) on the write connection:
  // `f()` returns a Status and may throw StorageError (mapped with to_write_status()).
  // Fails fast with unavailable while unwritable; an unavailable outcome turns the
  // writer unwritable.
  template <class F>
  Status write(F&& f) {
    std::lock_guard lock(db_mutex_);
    if (Status refused = refuse_if_unwritable(); !refused.ok()) return refused;
    Status status;
    try {
      connection_->settle();
      status = std::forward<F>(f)();
    } catch (const StorageError& error) {
      status = error.to_write_status();
    }
    connection_->settle();
    if (status == errc::unavailable) mark_unwritable(status.to_string());
    return status;
  }

 private:
  struct Pending {
    AppendRequest request;
    AppendCallback on_done;
    Status status;
  };

  void run();
  void commit_group(std::vector<Pending>& group);
  void probe();
  Status refuse_if_unwritable() const;
  void mark_unwritable(const std::string& reason);

  WriterOptions options_;

  mutable std::mutex db_mutex_;  // guards connection_ (and the backend's use of it)
  std::unique_ptr<WriteConnection> connection_;

  // Guards queue_, stopping_, stats_, health_, next_probe_. Lock order: db_mutex_ first.
  mutable std::mutex queue_mutex_;
  std::condition_variable queue_cv_;
  std::deque<Pending> queue_;
  bool stopping_ = false;
  WriterStats stats_;
  StoreHealth health_;
  std::chrono::steady_clock::time_point next_probe_{};

  std::thread thread_;  // starts after everything above is constructed
  std::thread::id thread_id_;  // set once in the constructor; read by append_sync
};

}  // namespace d4gr::storage
