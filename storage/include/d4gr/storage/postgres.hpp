// d4gr/storage/postgres.hpp — RAII wrappers over libpq, the PostgreSQL C API.
//
// Building blocks of the PostgreSQL backend; the rest of d4gr uses Store (store.hpp).
// Every failure throws StorageError with the SQLSTATE (error.hpp: errc_from_sqlstate)
// and the server's message; a failure that lost the connection is errc::unavailable.
//
//   PgConnection  owns a PGconn*; PQfinish in the destructor. query() prepares each SQL
//                 text once per connection (named statements, cached by text) and runs
//                 it with its parameters — values never become SQL text.
//   PgResult      owns a PGresult*; PQclear in the destructor.
//   PgParams      the parameters of one statement, in text format ($1, $2, ...).
//   PgTransaction BEGIN in the constructor, ROLLBACK in the destructor unless commit().
//
// A connection is not thread-safe: whoever owns one serialises its use (the writer's
// mutex, a reader lease), exactly as with sqlite.hpp.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

struct pg_conn;
struct pg_result;

namespace d4gr::storage {

// True for a location Store::open hands to PostgreSQL: postgresql://... or postgres://...
bool is_postgres_url(std::string_view location) noexcept;
// The URL with any password replaced by "***" (for logs, StoreInfo and messages).
std::string redact_postgres_url(const std::string& url);

class PgParams {
 public:
  PgParams& text(std::string_view value);
  PgParams& int64(std::int64_t value);
  // Written with 17 significant digits, so the double reads back bit for bit.
  PgParams& real(double value);
  PgParams& null();
  PgParams& optional_int64(const std::optional<std::int64_t>& value);
  PgParams& optional_real(const std::optional<double>& value);
  PgParams& optional_text(const std::optional<std::string>& value);

  int size() const noexcept { return static_cast<int>(values_.size()); }
  // PQexecPrepared's paramValues: nullptr for NULL, else the text. Valid while *this is.
  std::vector<const char*> pointers() const;

 private:
  std::vector<std::string> values_;
  std::vector<bool> is_null_;
};

class PgResult {
 public:
  explicit PgResult(pg_result* result) noexcept;
  int rows() const noexcept;
  bool is_null(int row, int column) const noexcept;
  std::string text(int row, int column) const;
  std::int64_t int64(int row, int column) const;
  double real(int row, int column) const;
  bool boolean(int row, int column) const;  // PostgreSQL's text form: "t" / "f"
  std::optional<std::int64_t> optional_int64(int row, int column) const;
  std::optional<double> optional_real(int row, int column) const;
  std::optional<std::string> optional_text(int row, int column) const;
  // Rows an INSERT / UPDATE / DELETE touched (PQcmdTuples).
  std::int64_t affected() const noexcept;
  pg_result* raw() const noexcept { return result_.get(); }

 private:
  struct Clear {
    void operator()(pg_result* result) const noexcept;
  };
  std::unique_ptr<pg_result, Clear> result_;
};

class PgConnection {
 public:
  // Connects to `url` (postgresql://user@host:port/db?options...). Defaults that the URL
  // may override: connect_timeout=5, application_name=d4gr, TCP keepalives on,
  // tcp_user_timeout=30000 (ms). Throws
  // StorageError (unavailable when the server cannot be reached or refuses for now).
  explicit PgConnection(std::string url);
  ~PgConnection();
  PgConnection(PgConnection&& other) noexcept;
  PgConnection& operator=(PgConnection&& other) noexcept;
  PgConnection(const PgConnection&) = delete;
  PgConnection& operator=(const PgConnection&) = delete;

  // Simple-query protocol, no parameters: BEGIN / COMMIT / SAVEPOINT, DDL, SET.
  void exec(const std::string& sql);
  // One statement with $1, $2, ... bound to `params`, prepared once on this connection.
  PgResult query(const std::string& sql, const PgParams& params = {});
  // The same without the cache, for SQL whose text varies (an IN list of any length).
  PgResult query_once(const std::string& sql, const PgParams& params);
  // COMMIT, and a check that it did commit: PostgreSQL answers COMMIT of an aborted
  // transaction with a ROLLBACK, which must never read as durable. Throws StorageError.
  void commit();
  // The first column of the first row as text ("" when there is no row).
  std::string query_text(const std::string& sql, const PgParams& params = {});

  // Connected and usable as far as libpq knows (a dead server is noticed on next use).
  bool connected() const noexcept;
  // connected(), after reading whatever the server sent while we were idle (without
  // blocking): a server that restarted or closed this connection is noticed here, before
  // a statement is sent, so the caller can reconnect without losing anything.
  bool alive() noexcept;
  // A transaction is open, or aborted and waiting for ROLLBACK.
  bool in_transaction() const noexcept;
  // Drops the connection and connects again (prepared statements are forgotten).
  // Throws StorageError like the constructor.
  void reconnect();
  int server_version() const noexcept;  // e.g. 150018
  const std::string& url() const noexcept { return url_; }

 private:
  void connect();
  void close() noexcept;
  // Throws for a failed result (or nullptr: out of memory / connection gone).
  PgResult check(pg_result* result, std::string_view context) const;

  pg_conn* conn_ = nullptr;
  std::string url_;
  std::unordered_map<std::string, std::string> prepared_;  // SQL text -> statement name
};

class PgTransaction {
 public:
  // `begin` is the statement that opens it, e.g. "BEGIN" or
  // "BEGIN ISOLATION LEVEL REPEATABLE READ, READ ONLY" (one snapshot for several reads).
  explicit PgTransaction(PgConnection& db, const char* begin = "BEGIN");
  ~PgTransaction();
  PgTransaction(const PgTransaction&) = delete;
  PgTransaction& operator=(const PgTransaction&) = delete;

  void commit();

 private:
  PgConnection& db_;
  bool done_ = false;
};

}  // namespace d4gr::storage
