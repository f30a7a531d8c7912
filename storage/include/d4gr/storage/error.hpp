// d4gr/storage/error.hpp — how the storage room reports failure.
//
// The room: durable storage for d4gr (sessions, the append-only dialogue history, hashed
// tokens, domain documents) on SQLite or PostgreSQL. Inside the room every database
// failure becomes a StorageError exception carrying the SQLite extended result code or the
// PostgreSQL SQLSTATE, and the message. At the
// public boundary (Store) expected outcomes are values: writes return a Status whose
// errc says what happened (duplicate id, unknown session, wrong sequence number, queue
// full ...), reads return std::optional / std::vector. A read throws StorageError only
// when the database itself fails (I/O error, corruption; on PostgreSQL also a lost
// connection, as unavailable).
//
// Storage faults are a state, not a bug: a full disk, a read-only file or file system,
// or a failing write/fsync is errc::unavailable (retryable, HTTP 503 + Retry-After), and
// the Store tracks it (Store::health()). io_error is kept for what a retry cannot fix
// (corruption, misuse, unexpected SQLite failures).
//
// errc is a std::error_code enum, so a Status converts to std::error_code for callers
// that already speak that language (e.g. Asio completion handlers).
#pragma once

#include <iosfwd>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>

namespace d4gr::storage {

// Outcome codes. The comment says how the server is expected to map each one.
enum class errc {
  ok = 0,
  busy,              // write queue full or database locked: retry later (HTTP 503)
  stopped,           // the store is stopping and accepts no more writes (503)
  not_found,         // unknown session or token (404)
  already_exists,    // duplicate session id, token id or token hash (409)
  session_ended,     // the session is ended; its history is closed (409)
  bad_sequence,      // seq numbers not exactly last_seq+1, +2, ... (a caller bug: 500)
  invalid_argument,  // a malformed record (empty id, bad hash, wrong user count) (400)
  schema_too_new,    // the database was written by a newer d4gr; refused
  io_error,          // any other SQLite failure: corruption, misuse ... (500)
  unavailable,       // the store cannot write now: disk full, read-only, write/fsync I/O
                     // error; on PostgreSQL also a lost connection or a read-only standby.
                     // Retryable: HTTP 503 storage_unavailable with Retry-After.
                     // Reads keep working; writes resume by themselves (Store::health()).
  not_supported,     // this backend cannot do it (backup_to on PostgreSQL: use pg_dump)
  not_owner,         // another live replica owns the session (redirect there, 307), or this
                     // replica's registration was taken over by a newer process with its id
};

const std::error_category& storage_category() noexcept;
std::error_code make_error_code(errc e) noexcept;
// Stable lower-case name of the code, e.g. "bad_sequence".
const char* to_string(errc e) noexcept;
std::ostream& operator<<(std::ostream& os, errc e);

// Maps an SQLite (extended) result code to the closest errc. unavailable for
// SQLITE_FULL, every SQLITE_READONLY_*, and the SQLITE_IOERR_* codes of writing,
// syncing, truncating, deleting and growing files (WRITE, FSYNC, DIR_FSYNC, TRUNCATE,
// DELETE, SHMOPEN, SHMSIZE, SHMMAP, ...ATOMIC); io_error for the rest of SQLITE_IOERR
// (reads, locks, CORRUPTFS, DATA) and for SQLITE_CORRUPT / SQLITE_NOTADB.
errc errc_from_sqlite(int sqlite_code) noexcept;
// The same, for a failure while writing: also SQLITE_CANTOPEN is unavailable (SQLite
// could not create or open a journal, WAL or -shm file, e.g. in a read-only directory).
// On open or on a read, CANTOPEN stays io_error (a wrong path is not a transient fault).
errc errc_from_sqlite_write(int sqlite_code) noexcept;
// Maps a PostgreSQL SQLSTATE (five characters) to the closest errc. unavailable for the
// states a retry later can cure: connection exceptions (08), insufficient resources (53:
// disk full, out of memory, too many connections), operator intervention (57P01..57P05:
// shutdown, crash, cannot connect now), read_only_sql_transaction (25006: a standby or
// default_transaction_read_only) and system I/O errors (58); busy for lock and
// serialization conflicts (55P03, 40001, 40P01) and a cancelled statement (57014);
// already_exists / not_found / invalid_argument for unique, foreign key and other
// integrity or data errors (23, 22); io_error for the rest. An empty SQLSTATE (a
// client-side failure) is io_error; a lost connection is classified by the caller.
errc errc_from_sqlstate(std::string_view sqlstate) noexcept;

// The result of one storage operation: a code plus a human-readable message that
// names the offending value ("expected seq 4, got 6"). Default-constructed = success.
class Status {
 public:
  Status() noexcept = default;
  Status(errc code, std::string message = {});  // NOLINT: implicit from errc is intended

  bool ok() const noexcept { return code_ == errc::ok; }
  errc code() const noexcept { return code_; }
  const std::string& message() const noexcept { return message_; }
  std::error_code error_code() const noexcept { return make_error_code(code_); }
  // "bad_sequence: expected seq 4, got 6" (or "ok").
  std::string to_string() const;

  friend bool operator==(const Status& s, errc e) noexcept { return s.code_ == e; }

 private:
  errc code_ = errc::ok;
  std::string message_;
};

std::ostream& operator<<(std::ostream& os, const Status& s);

// Thrown inside the storage room (and by Store::open and by reads on I/O failure).
class StorageError : public std::runtime_error {
 public:
  StorageError(errc code, int sqlite_code, const std::string& message);
  // A PostgreSQL failure: `sqlstate` is the server's SQLSTATE, empty for a client-side one.
  static StorageError postgres(errc code, std::string sqlstate, const std::string& message);

  errc code() const noexcept { return code_; }
  // The SQLite extended result code, or 0 when the error did not come from SQLite.
  int sqlite_code() const noexcept { return sqlite_code_; }
  // The PostgreSQL SQLSTATE, or empty when the error did not come from a PostgreSQL server.
  const std::string& sqlstate() const noexcept { return sqlstate_; }
  Status to_status() const { return Status{code_, what()}; }
  // to_status() for a failed write: the code re-mapped with errc_from_sqlite_write.
  Status to_write_status() const;

 private:
  errc code_;
  int sqlite_code_;
  std::string sqlstate_;
};

}  // namespace d4gr::storage

template <>
struct std::is_error_code_enum<d4gr::storage::errc> : std::true_type {};
