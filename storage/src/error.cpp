#include "d4gr/storage/error.hpp"

#include <sqlite3.h>

#include <ostream>

namespace d4gr::storage {

namespace {

class storage_category_impl final : public std::error_category {
 public:
  const char* name() const noexcept override { return "d4gr.storage"; }
  std::string message(int ev) const override { return to_string(static_cast<errc>(ev)); }
};

}  // namespace

const std::error_category& storage_category() noexcept {
  static const storage_category_impl category;  // immutable, so not a mutable global
  return category;
}

std::error_code make_error_code(errc e) noexcept {
  return {static_cast<int>(e), storage_category()};
}

const char* to_string(errc e) noexcept {
  switch (e) {
    case errc::ok: return "ok";
    case errc::busy: return "busy";
    case errc::stopped: return "stopped";
    case errc::not_found: return "not_found";
    case errc::already_exists: return "already_exists";
    case errc::session_ended: return "session_ended";
    case errc::bad_sequence: return "bad_sequence";
    case errc::invalid_argument: return "invalid_argument";
    case errc::schema_too_new: return "schema_too_new";
    case errc::io_error: return "io_error";
    case errc::unavailable: return "unavailable";
    case errc::not_supported: return "not_supported";
    case errc::not_owner: return "not_owner";
  }
  return "unknown";
}

std::ostream& operator<<(std::ostream& os, errc e) { return os << to_string(e); }

errc errc_from_sqlite(int sqlite_code) noexcept {
  switch (sqlite_code) {
    case SQLITE_OK:
    case SQLITE_DONE:
    case SQLITE_ROW:
      return errc::ok;
    case SQLITE_CONSTRAINT_PRIMARYKEY:
    case SQLITE_CONSTRAINT_UNIQUE:
      return errc::already_exists;
    case SQLITE_CONSTRAINT_FOREIGNKEY:
      return errc::not_found;
    // The I/O errors of putting bytes on the disk: out of space, quota, a read-only or
    // failing device. The data already committed is intact, so retrying later is right.
    case SQLITE_IOERR_WRITE:
    case SQLITE_IOERR_FSYNC:
    case SQLITE_IOERR_DIR_FSYNC:
    case SQLITE_IOERR_TRUNCATE:
    case SQLITE_IOERR_DELETE:
    case SQLITE_IOERR_SHMOPEN:
    case SQLITE_IOERR_SHMSIZE:
    case SQLITE_IOERR_SHMMAP:
    case SQLITE_IOERR_BEGIN_ATOMIC:
    case SQLITE_IOERR_COMMIT_ATOMIC:
    case SQLITE_IOERR_ROLLBACK_ATOMIC:
      return errc::unavailable;
    default:
      break;
  }
  switch (sqlite_code & 0xff) {  // primary result code
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
      return errc::busy;
    case SQLITE_FULL:
    case SQLITE_READONLY:  // every SQLITE_READONLY_* extended code
      return errc::unavailable;
    case SQLITE_CONSTRAINT:
    case SQLITE_MISMATCH:
    case SQLITE_RANGE:
    case SQLITE_TOOBIG:
      return errc::invalid_argument;
    default:
      return errc::io_error;
  }
}

errc errc_from_sqlite_write(int sqlite_code) noexcept {
  if ((sqlite_code & 0xff) == SQLITE_CANTOPEN) return errc::unavailable;
  return errc_from_sqlite(sqlite_code);
}

errc errc_from_sqlstate(std::string_view state) noexcept {
  if (state.size() != 5) return errc::io_error;
  const std::string_view cls = state.substr(0, 2);
  if (state == "23505") return errc::already_exists;  // unique_violation
  if (state == "23503") return errc::not_found;       // foreign_key_violation
  if (state == "25006") return errc::unavailable;     // read_only_sql_transaction
  if (state == "55P03" || state == "40001" || state == "40P01" || state == "57014") {
    return errc::busy;  // lock_not_available, serialization_failure, deadlock, cancelled
  }
  if (state == "57P01" || state == "57P02" || state == "57P03" || state == "57P04" ||
      state == "57P05") {
    return errc::unavailable;  // shutdown, crash, cannot connect now, database dropped, idle
  }
  if (cls == "08" || cls == "53" || cls == "58") return errc::unavailable;
  if (cls == "23" || cls == "22") return errc::invalid_argument;
  return errc::io_error;
}

Status::Status(errc code, std::string message) : code_(code), message_(std::move(message)) {}

std::string Status::to_string() const {
  std::string out = storage::to_string(code_);
  if (!message_.empty()) {
    out += ": ";
    out += message_;
  }
  return out;
}

std::ostream& operator<<(std::ostream& os, const Status& s) { return os << s.to_string(); }

StorageError::StorageError(errc code, int sqlite_code, const std::string& message)
    : std::runtime_error(message), code_(code), sqlite_code_(sqlite_code) {}

StorageError StorageError::postgres(errc code, std::string sqlstate, const std::string& message) {
  StorageError error(code, 0, message);
  error.sqlstate_ = std::move(sqlstate);
  return error;
}

Status StorageError::to_write_status() const {
  // Only CANTOPEN reads differently on a write; every other code stands as thrown.
  const bool cantopen = sqlite_code_ != 0 && (sqlite_code_ & 0xff) == SQLITE_CANTOPEN;
  return Status{cantopen ? errc::unavailable : code_, what()};
}

}  // namespace d4gr::storage
