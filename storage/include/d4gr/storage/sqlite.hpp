// d4gr/storage/sqlite.hpp — RAII wrappers over the SQLite C API.
//
// Building blocks of the storage room; the rest of d4gr uses Store (store.hpp). Every
// failure throws StorageError with the SQLite extended result code and message (and
// the SQL text when a statement failed), so the room never checks return codes twice.
//
//   Database    owns a sqlite3* connection; closes it in the destructor. It also keeps
//               a per-connection cache of prepared statements (cached()).
//   Statement   owns a sqlite3_stmt*; finalizes it in the destructor. Bind indices
//               are 1-based and column indices 0-based, exactly as in SQLite.
//   Transaction BEGIN in the constructor, ROLLBACK in the destructor unless commit().
//   Savepoint   SAVEPOINT in the constructor, ROLLBACK TO + RELEASE in the destructor
//               unless release(); lets one request in a group transaction fail alone.
//
// A connection is not thread-safe here (it is opened SQLITE_OPEN_NOMUTEX): whoever owns
// one serialises its use, as Writer and ReaderPool do with a mutex.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>

struct sqlite3;
struct sqlite3_stmt;

namespace d4gr::storage {

class Database;

class Statement {
 public:
  Statement(Database& db, std::string_view sql);
  ~Statement();
  Statement(Statement&& other) noexcept;
  Statement& operator=(Statement&& other) noexcept;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  Statement& bind_int64(int index, std::int64_t value);
  Statement& bind_double(int index, double value);
  Statement& bind_text(int index, std::string_view value);
  Statement& bind_null(int index);
  Statement& bind_optional_int64(int index, const std::optional<std::int64_t>& value);
  Statement& bind_optional_double(int index, const std::optional<double>& value);

  // Advances; true when a row is available, false when done. Throws on error.
  bool step();
  // Steps a statement that returns no rows (INSERT/UPDATE/DDL).
  void run();
  // Ready the statement for another execution; releases any read snapshot it holds.
  void reset() noexcept;
  void clear_bindings() noexcept;

  bool column_is_null(int column) const;
  std::int64_t column_int64(int column) const;
  double column_double(int column) const;
  std::string column_text(int column) const;
  std::optional<std::int64_t> column_optional_int64(int column) const;
  std::optional<double> column_optional_double(int column) const;

  sqlite3_stmt* handle() const noexcept { return stmt_; }
  std::string sql() const;

 private:
  friend class Database;  // re-points its cached statements when it is moved

  void check_bind(int rc, int index);

  Database* db_ = nullptr;
  sqlite3_stmt* stmt_ = nullptr;
};

// A cached statement checked out of a Database; resets it and clears its bindings when
// it goes out of scope, so no lingering statement pins a WAL snapshot.
class StatementLease {
 public:
  explicit StatementLease(Statement& statement) noexcept : statement_(&statement) {}
  ~StatementLease();
  StatementLease(const StatementLease&) = delete;
  StatementLease& operator=(const StatementLease&) = delete;

  Statement& operator*() const noexcept { return *statement_; }
  Statement* operator->() const noexcept { return statement_; }

 private:
  Statement* statement_;
};

// read_write(_create) falls back to read-only, as SQLite does, when the file cannot be
// opened for writing (check Database::read_only()). read_only_immutable opens with
// `immutable=1`: no locks and no -shm, the only way to read a WAL database on a
// read-only file system that has no -shm file; correct only while nobody can write it.
enum class OpenMode { read_write_create, read_write, read_only, read_only_immutable };

class Database {
 public:
  explicit Database(const std::string& path, OpenMode mode = OpenMode::read_write_create);
  ~Database();
  Database(Database&& other) noexcept;
  Database& operator=(Database&& other) noexcept;
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  // Runs one or more SQL statements that return no rows of interest.
  void exec(const std::string& sql);
  // The first column of the first row of `sql` (e.g. "PRAGMA journal_mode"), as text
  // or integer; empty / 0 when there is no row.
  std::string query_text(const std::string& sql);
  std::int64_t query_int64(const std::string& sql);

  void set_busy_timeout(std::chrono::milliseconds timeout);
  // A prepared statement from this connection's cache (prepared on first use).
  StatementLease cached(const std::string& sql);

  // True while a transaction is open (SQLite may end one on its own after some errors).
  bool in_transaction() const noexcept;
  // True when the main database is read-only on this connection (opened read-only, or
  // SQLite fell back to read-only because the file or file system is not writable).
  bool read_only() const noexcept;
  std::int64_t changes() const noexcept;
  sqlite3* handle() const noexcept { return db_; }
  const std::string& path() const noexcept { return path_; }

  // Throws StorageError for `rc`, with this connection's error message and `context`.
  [[noreturn]] void fail(int rc, std::string_view context) const;

 private:
  void close() noexcept;
  void adopt_cache() noexcept;

  sqlite3* db_ = nullptr;
  std::string path_;
  std::unordered_map<std::string, std::unique_ptr<Statement>> cache_;
};

class Transaction {
 public:
  enum class Mode { deferred, immediate };

  explicit Transaction(Database& db, Mode mode = Mode::immediate);
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;

  void commit();

 private:
  Database& db_;
  bool done_ = false;
};

class Savepoint {
 public:
  // `name` must be a plain SQL identifier (it is spliced into the SQL text).
  Savepoint(Database& db, std::string name);
  ~Savepoint();
  Savepoint(const Savepoint&) = delete;
  Savepoint& operator=(const Savepoint&) = delete;

  // Keeps the work done since the savepoint (as part of the enclosing transaction).
  void release();
  // Undoes the work done since the savepoint; the enclosing transaction stays open.
  void rollback();

 private:
  Database& db_;
  std::string name_;
  bool done_ = false;
};

}  // namespace d4gr::storage
