#include "d4gr/storage/postgres.hpp"

#include <libpq-fe.h>

#include <array>
#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstdlib>
#include <utility>

#include "d4gr/storage/error.hpp"

namespace d4gr::storage {

bool is_postgres_url(std::string_view location) noexcept {
  return location.starts_with("postgresql://") || location.starts_with("postgres://");
}

std::string redact_postgres_url(const std::string& url) {
  // scheme://user:password@host... — only the userinfo part can hold a password.
  const auto scheme = url.find("://");
  if (scheme == std::string::npos) return url;
  const auto start = scheme + 3;
  const auto at = url.find('@', start);
  const auto slash = url.find('/', start);
  std::string out = url;
  if (at != std::string::npos && (slash == std::string::npos || at < slash)) {
    const auto colon = url.find(':', start);
    if (colon != std::string::npos && colon < at) out = url.substr(0, colon + 1) + "***" + url.substr(at);
  }
  // ...?password=... as a query parameter.
  for (std::size_t p = out.find("password="); p != std::string::npos; p = out.find("password=", p + 1)) {
    if (p == 0 || (out[p - 1] != '?' && out[p - 1] != '&')) continue;
    const auto end = out.find('&', p);
    out = out.substr(0, p + 9) + "***" + (end == std::string::npos ? "" : out.substr(end));
  }
  return out;
}

// ---- PgParams ---------------------------------------------------------------------

PgParams& PgParams::text(std::string_view value) {
  values_.emplace_back(value);
  is_null_.push_back(false);
  return *this;
}

PgParams& PgParams::int64(std::int64_t value) { return text(std::to_string(value)); }

PgParams& PgParams::real(double value) {
  std::array<char, 64> buffer{};
  const int n = std::snprintf(buffer.data(), buffer.size(), "%.17g", value);
  return text(std::string_view(buffer.data(), static_cast<std::size_t>(n > 0 ? n : 0)));
}

PgParams& PgParams::null() {
  values_.emplace_back();
  is_null_.push_back(true);
  return *this;
}

PgParams& PgParams::optional_int64(const std::optional<std::int64_t>& value) {
  return value ? int64(*value) : null();
}

PgParams& PgParams::optional_real(const std::optional<double>& value) {
  return value ? real(*value) : null();
}

PgParams& PgParams::optional_text(const std::optional<std::string>& value) {
  return value ? text(*value) : null();
}

std::vector<const char*> PgParams::pointers() const {
  std::vector<const char*> out;
  out.reserve(values_.size());
  for (std::size_t i = 0; i < values_.size(); ++i) {
    out.push_back(is_null_[i] ? nullptr : values_[i].c_str());
  }
  return out;
}

// ---- PgResult ---------------------------------------------------------------------

void PgResult::Clear::operator()(pg_result* result) const noexcept { PQclear(result); }

PgResult::PgResult(pg_result* result) noexcept : result_(result) {}

int PgResult::rows() const noexcept { return PQntuples(result_.get()); }

bool PgResult::is_null(int row, int column) const noexcept {
  return PQgetisnull(result_.get(), row, column) == 1;
}

std::string PgResult::text(int row, int column) const {
  const char* value = PQgetvalue(result_.get(), row, column);
  const int length = PQgetlength(result_.get(), row, column);
  return value == nullptr ? std::string() : std::string(value, static_cast<std::size_t>(length));
}

std::int64_t PgResult::int64(int row, int column) const {
  const char* value = PQgetvalue(result_.get(), row, column);
  const int length = PQgetlength(result_.get(), row, column);
  std::int64_t out = 0;
  const auto [end, ec] = std::from_chars(value, value + length, out);
  if (ec != std::errc() || end != value + length) {
    throw StorageError::postgres(errc::io_error, "",
                                 "not an integer in column " + std::to_string(column) + ": '" +
                                     text(row, column) + "'");
  }
  return out;
}

double PgResult::real(int row, int column) const {
  const std::string value = text(row, column);
  char* end = nullptr;
  errno = 0;
  const double out = std::strtod(value.c_str(), &end);  // "%.17g" and float8out both parse
  if (end == value.c_str() || *end != '\0') {
    throw StorageError::postgres(errc::io_error, "",
                                 "not a number in column " + std::to_string(column) + ": '" + value + "'");
  }
  return out;
}

bool PgResult::boolean(int row, int column) const { return text(row, column) == "t"; }

std::optional<std::int64_t> PgResult::optional_int64(int row, int column) const {
  if (is_null(row, column)) return std::nullopt;
  return int64(row, column);
}

std::optional<double> PgResult::optional_real(int row, int column) const {
  if (is_null(row, column)) return std::nullopt;
  return real(row, column);
}

std::optional<std::string> PgResult::optional_text(int row, int column) const {
  if (is_null(row, column)) return std::nullopt;
  return text(row, column);
}

std::int64_t PgResult::affected() const noexcept {
  const char* n = PQcmdTuples(result_.get());
  std::int64_t out = 0;
  if (n != nullptr) std::from_chars(n, n + std::char_traits<char>::length(n), out);
  return out;
}

// ---- PgConnection -----------------------------------------------------------------

PgConnection::PgConnection(std::string url) : url_(std::move(url)) { connect(); }

PgConnection::~PgConnection() { close(); }

PgConnection::PgConnection(PgConnection&& other) noexcept
    : conn_(std::exchange(other.conn_, nullptr)),
      url_(std::move(other.url_)),
      prepared_(std::move(other.prepared_)) {}

PgConnection& PgConnection::operator=(PgConnection&& other) noexcept {
  if (this != &other) {
    close();
    conn_ = std::exchange(other.conn_, nullptr);
    url_ = std::move(other.url_);
    prepared_ = std::move(other.prepared_);
  }
  return *this;
}

void PgConnection::close() noexcept {
  prepared_.clear();
  if (conn_ != nullptr) {
    PQfinish(conn_);
    conn_ = nullptr;
  }
}

void PgConnection::connect() {
  // Keywords are applied in order and the URL (dbname, expanded) comes last, so whatever
  // the URL says wins over these defaults. keepalives and tcp_user_timeout: a vanished
  // server host is noticed within about 30 s, idle or mid-statement, instead of a write
  // hanging for the TCP retransmission timeout (many minutes).
  const std::array<const char*, 8> keys{"connect_timeout", "application_name", "keepalives",
                                        "keepalives_idle", "keepalives_interval",
                                        "tcp_user_timeout", "dbname", nullptr};
  const std::array<const char*, 8> values{"5", "d4gr", "1", "10", "5", "30000", url_.c_str(), nullptr};
  conn_ = PQconnectdbParams(keys.data(), values.data(), 1);
  if (conn_ == nullptr) {
    throw StorageError::postgres(errc::unavailable, "", "out of memory connecting to PostgreSQL");
  }
  if (PQstatus(conn_) != CONNECTION_OK) {
    std::string message = PQerrorMessage(conn_);
    while (!message.empty() && (message.back() == '\n' || message.back() == ' ')) message.pop_back();
    close();
    // Authentication and unknown-database failures are not transient, but libpq gives
    // no SQLSTATE for them; the message says which it was.
    throw StorageError::postgres(errc::unavailable, "",
                                 "cannot connect to PostgreSQL at '" + redact_postgres_url(url_) +
                                     "': " + message);
  }
  // Errors and notices go to exceptions, not stderr.
  PQsetNoticeProcessor(conn_, [](void*, const char*) {}, nullptr);
}

void PgConnection::reconnect() {
  close();
  connect();
}

bool PgConnection::connected() const noexcept {
  return conn_ != nullptr && PQstatus(conn_) == CONNECTION_OK;
}

bool PgConnection::alive() noexcept {
  // An idle connection receives nothing but notices — and the FATAL message a server
  // sends before it closes the connection (a shutdown, a crash). The first read takes
  // that message, the second then sees the end of the stream.
  for (int i = 0; i < 2; ++i) {
    if (conn_ == nullptr || PQstatus(conn_) != CONNECTION_OK) return false;
    if (PQconsumeInput(conn_) == 0) return false;  // EOF or an error on the socket
  }
  return PQstatus(conn_) == CONNECTION_OK;
}

bool PgConnection::in_transaction() const noexcept {
  if (conn_ == nullptr) return false;
  const PGTransactionStatusType status = PQtransactionStatus(conn_);
  return status == PQTRANS_INTRANS || status == PQTRANS_INERROR || status == PQTRANS_ACTIVE;
}

int PgConnection::server_version() const noexcept {
  return conn_ != nullptr ? PQserverVersion(conn_) : 0;
}

PgResult PgConnection::check(pg_result* raw, std::string_view context) const {
  PgResult result(raw);
  const ExecStatusType status = raw != nullptr ? PQresultStatus(raw) : PGRES_FATAL_ERROR;
  if (status == PGRES_COMMAND_OK || status == PGRES_TUPLES_OK) return result;

  std::string sqlstate;
  std::string message;
  if (raw != nullptr) {
    if (const char* s = PQresultErrorField(raw, PG_DIAG_SQLSTATE)) sqlstate = s;
    message = PQresultErrorMessage(raw);
  }
  if (message.empty() && conn_ != nullptr) message = PQerrorMessage(conn_);
  while (!message.empty() && (message.back() == '\n' || message.back() == ' ')) message.pop_back();
  errc code = errc_from_sqlstate(sqlstate);
  if (conn_ == nullptr || PQstatus(conn_) != CONNECTION_OK) code = errc::unavailable;  // lost it
  if (!sqlstate.empty()) message += " [SQLSTATE " + sqlstate + "]";
  message += " (";
  message += context;
  message += ")";
  throw StorageError::postgres(code, std::move(sqlstate), message);
}

void PgConnection::exec(const std::string& sql) {
  if (conn_ == nullptr) throw StorageError::postgres(errc::unavailable, "", "not connected to PostgreSQL");
  check(PQexec(conn_, sql.c_str()), "executing: " + sql);
}

PgResult PgConnection::query(const std::string& sql, const PgParams& params) {
  if (conn_ == nullptr) throw StorageError::postgres(errc::unavailable, "", "not connected to PostgreSQL");
  auto it = prepared_.find(sql);
  if (it == prepared_.end()) {
    std::string name = "d4gr_" + std::to_string(prepared_.size() + 1);
    // Parameter types are left to the server to infer from the statement.
    check(PQprepare(conn_, name.c_str(), sql.c_str(), params.size(), nullptr), "preparing: " + sql);
    it = prepared_.emplace(sql, std::move(name)).first;
  }
  const std::vector<const char*> values = params.pointers();
  return check(PQexecPrepared(conn_, it->second.c_str(), params.size(), values.data(), nullptr,
                              nullptr, 0),
               "executing: " + sql);
}

PgResult PgConnection::query_once(const std::string& sql, const PgParams& params) {
  if (conn_ == nullptr) throw StorageError::postgres(errc::unavailable, "", "not connected to PostgreSQL");
  const std::vector<const char*> values = params.pointers();
  return check(PQexecParams(conn_, sql.c_str(), params.size(), nullptr, values.data(), nullptr,
                            nullptr, 0),
               "executing: " + sql);
}

void PgConnection::commit() {
  if (conn_ == nullptr) throw StorageError::postgres(errc::unavailable, "", "not connected to PostgreSQL");
  const bool aborted = PQtransactionStatus(conn_) == PQTRANS_INERROR;
  const PgResult result = check(PQexec(conn_, "COMMIT"), "executing: COMMIT");
  const std::string_view tag = PQcmdStatus(result.raw());
  if (aborted || tag != "COMMIT") {
    throw StorageError::postgres(errc::io_error, "",
                                 "COMMIT did not commit (the transaction was aborted; server said '" +
                                     std::string(tag) + "')");
  }
}

std::string PgConnection::query_text(const std::string& sql, const PgParams& params) {
  const PgResult result = query_once(sql, params);
  return result.rows() > 0 ? result.text(0, 0) : std::string();
}

// ---- PgTransaction ----------------------------------------------------------------

PgTransaction::PgTransaction(PgConnection& db, const char* begin) : db_(db) { db_.exec(begin); }

PgTransaction::~PgTransaction() {
  if (done_ || !db_.in_transaction()) return;
  try {
    db_.exec("ROLLBACK");
  } catch (const StorageError&) {
    // A lost connection rolled it back already; the server discards it.
  }
}

void PgTransaction::commit() {
  db_.commit();
  done_ = true;
}

}  // namespace d4gr::storage
