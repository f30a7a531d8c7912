#include "d4gr/storage/sqlite.hpp"

#include <sqlite3.h>

#include <limits>
#include <utility>

#include "d4gr/storage/error.hpp"

namespace d4gr::storage {

// ---- Statement ------------------------------------------------------------------

Statement::Statement(Database& db, std::string_view sql) : db_(&db) {
  if (sql.size() > static_cast<std::size_t>(std::numeric_limits<int>::max())) {
    throw StorageError(errc::invalid_argument, SQLITE_TOOBIG, "SQL text too long");
  }
  const char* tail = nullptr;
  const int rc = sqlite3_prepare_v3(db.handle(), sql.data(), static_cast<int>(sql.size()),
                                    SQLITE_PREPARE_PERSISTENT, &stmt_, &tail);
  if (rc != SQLITE_OK) {
    db.fail(rc, std::string("preparing: ") + std::string(sql));
  }
  if (stmt_ == nullptr) {
    throw StorageError(errc::invalid_argument, 0, "empty SQL statement");
  }
}

Statement::~Statement() {
  if (stmt_ != nullptr) sqlite3_finalize(stmt_);
}

Statement::Statement(Statement&& other) noexcept
    : db_(std::exchange(other.db_, nullptr)), stmt_(std::exchange(other.stmt_, nullptr)) {}

Statement& Statement::operator=(Statement&& other) noexcept {
  if (this != &other) {
    if (stmt_ != nullptr) sqlite3_finalize(stmt_);
    db_ = std::exchange(other.db_, nullptr);
    stmt_ = std::exchange(other.stmt_, nullptr);
  }
  return *this;
}

void Statement::check_bind(int rc, int index) {
  if (rc != SQLITE_OK) {
    db_->fail(rc, "binding parameter " + std::to_string(index) + " of: " + sql());
  }
}

Statement& Statement::bind_int64(int index, std::int64_t value) {
  check_bind(sqlite3_bind_int64(stmt_, index, value), index);
  return *this;
}

Statement& Statement::bind_double(int index, double value) {
  check_bind(sqlite3_bind_double(stmt_, index, value), index);
  return *this;
}

Statement& Statement::bind_text(int index, std::string_view value) {
  // SQLITE_TRANSIENT: SQLite copies the text, so the caller's buffer may go away.
  check_bind(sqlite3_bind_text64(stmt_, index, value.data(), value.size(), SQLITE_TRANSIENT,
                                 SQLITE_UTF8),
             index);
  return *this;
}

Statement& Statement::bind_null(int index) {
  check_bind(sqlite3_bind_null(stmt_, index), index);
  return *this;
}

Statement& Statement::bind_optional_int64(int index, const std::optional<std::int64_t>& value) {
  return value ? bind_int64(index, *value) : bind_null(index);
}

Statement& Statement::bind_optional_double(int index, const std::optional<double>& value) {
  return value ? bind_double(index, *value) : bind_null(index);
}

bool Statement::step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  // With sqlite3_prepare_v3 the step result is already the specific error code.
  db_->fail(rc, "executing: " + sql());
}

void Statement::run() {
  while (step()) {
  }
}

void Statement::reset() noexcept {
  if (stmt_ != nullptr) sqlite3_reset(stmt_);
}

void Statement::clear_bindings() noexcept {
  if (stmt_ != nullptr) sqlite3_clear_bindings(stmt_);
}

bool Statement::column_is_null(int column) const {
  return sqlite3_column_type(stmt_, column) == SQLITE_NULL;
}

std::int64_t Statement::column_int64(int column) const {
  return sqlite3_column_int64(stmt_, column);
}

double Statement::column_double(int column) const { return sqlite3_column_double(stmt_, column); }

std::string Statement::column_text(int column) const {
  const auto* text = sqlite3_column_text(stmt_, column);
  const int size = sqlite3_column_bytes(stmt_, column);  // after column_text, per the docs
  if (text == nullptr) return {};
  return std::string(reinterpret_cast<const char*>(text), static_cast<std::size_t>(size));
}

std::optional<std::int64_t> Statement::column_optional_int64(int column) const {
  if (column_is_null(column)) return std::nullopt;
  return column_int64(column);
}

std::optional<double> Statement::column_optional_double(int column) const {
  if (column_is_null(column)) return std::nullopt;
  return column_double(column);
}

std::string Statement::sql() const {
  const char* text = stmt_ != nullptr ? sqlite3_sql(stmt_) : nullptr;
  return text != nullptr ? std::string(text) : std::string();
}

StatementLease::~StatementLease() {
  statement_->reset();
  statement_->clear_bindings();
}

// ---- Database -------------------------------------------------------------------

namespace {

// file:<percent-encoded path>?immutable=1 (RFC 3986 path characters kept as they are).
std::string immutable_uri(const std::string& path) {
  static constexpr char hex[] = "0123456789ABCDEF";
  std::string uri = "file:";
  for (const unsigned char c : path) {
    const bool plain = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                       c == '/' || c == '-' || c == '_' || c == '.' || c == '~';
    if (plain) {
      uri += static_cast<char>(c);
    } else {
      uri += '%';
      uri += hex[c >> 4];
      uri += hex[c & 0xf];
    }
  }
  return uri + "?immutable=1";
}

}  // namespace

Database::Database(const std::string& path, OpenMode mode) : path_(path) {
  int flags = SQLITE_OPEN_NOMUTEX | SQLITE_OPEN_EXRESCODE;
  switch (mode) {
    case OpenMode::read_write_create: flags |= SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE; break;
    case OpenMode::read_write: flags |= SQLITE_OPEN_READWRITE; break;
    case OpenMode::read_only: flags |= SQLITE_OPEN_READONLY; break;
    case OpenMode::read_only_immutable: flags |= SQLITE_OPEN_READONLY | SQLITE_OPEN_URI; break;
  }
  const std::string name = mode == OpenMode::read_only_immutable ? immutable_uri(path) : path;
  const int rc = sqlite3_open_v2(name.c_str(), &db_, flags, nullptr);
  if (rc != SQLITE_OK) {
    const std::string message = db_ != nullptr ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
    close();
    throw StorageError(errc_from_sqlite(rc), rc, "opening database '" + path + "': " + message);
  }
  sqlite3_extended_result_codes(db_, 1);
  // Refuse the SQL features that can corrupt a database file (writable_schema etc.).
  sqlite3_db_config(db_, SQLITE_DBCONFIG_DEFENSIVE, 1, nullptr);
}

Database::~Database() { close(); }

Database::Database(Database&& other) noexcept
    : db_(std::exchange(other.db_, nullptr)),
      path_(std::move(other.path_)),
      cache_(std::move(other.cache_)) {
  adopt_cache();
}

Database& Database::operator=(Database&& other) noexcept {
  if (this != &other) {
    close();
    db_ = std::exchange(other.db_, nullptr);
    path_ = std::move(other.path_);
    cache_ = std::move(other.cache_);
    adopt_cache();
  }
  return *this;
}

void Database::adopt_cache() noexcept {
  // Cached statements report errors through their Database; after a move that is this
  // one, not the moved-from shell (which has no connection, and may be gone).
  for (auto& entry : cache_) entry.second->db_ = this;
}

void Database::close() noexcept {
  cache_.clear();  // statements must be finalized before the connection closes
  if (db_ != nullptr) {
    sqlite3_close_v2(db_);
    db_ = nullptr;
  }
}

void Database::exec(const std::string& sql) {
  char* error = nullptr;
  const int rc = sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &error);
  if (rc != SQLITE_OK) {
    std::string message = error != nullptr ? error : sqlite3_errstr(rc);
    sqlite3_free(error);
    throw StorageError(errc_from_sqlite(rc), rc, message + " (executing: " + sql + ")");
  }
}

std::string Database::query_text(const std::string& sql) {
  Statement statement(*this, sql);
  return statement.step() ? statement.column_text(0) : std::string();
}

std::int64_t Database::query_int64(const std::string& sql) {
  Statement statement(*this, sql);
  return statement.step() ? statement.column_int64(0) : 0;
}

void Database::set_busy_timeout(std::chrono::milliseconds timeout) {
  const auto ms = std::min<std::chrono::milliseconds::rep>(timeout.count(),
                                                           std::numeric_limits<int>::max());
  const int rc = sqlite3_busy_timeout(db_, static_cast<int>(std::max<decltype(ms)>(ms, 0)));
  if (rc != SQLITE_OK) fail(rc, "setting busy_timeout");
}

StatementLease Database::cached(const std::string& sql) {
  auto it = cache_.find(sql);
  if (it == cache_.end()) {
    it = cache_.emplace(sql, std::make_unique<Statement>(*this, sql)).first;
  }
  return StatementLease(*it->second);
}

bool Database::in_transaction() const noexcept { return sqlite3_get_autocommit(db_) == 0; }

bool Database::read_only() const noexcept { return sqlite3_db_readonly(db_, "main") == 1; }

std::int64_t Database::changes() const noexcept { return sqlite3_changes64(db_); }

void Database::fail(int rc, std::string_view context) const {
  std::string message = db_ != nullptr ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
  message += " (";
  message += context;
  message += ")";
  throw StorageError(errc_from_sqlite(rc), rc, message);
}

// ---- Transaction / Savepoint ----------------------------------------------------

Transaction::Transaction(Database& db, Mode mode) : db_(db) {
  db_.cached(mode == Mode::immediate ? "BEGIN IMMEDIATE" : "BEGIN DEFERRED")->run();
}

Transaction::~Transaction() {
  if (done_ || !db_.in_transaction()) return;
  try {
    db_.cached("ROLLBACK")->run();
  } catch (const StorageError&) {
    // Nothing more can be done in a destructor; SQLite rolls back on close anyway.
  }
}

void Transaction::commit() {
  db_.cached("COMMIT")->run();
  done_ = true;
}

Savepoint::Savepoint(Database& db, std::string name) : db_(db), name_(std::move(name)) {
  db_.cached("SAVEPOINT " + name_)->run();
}

Savepoint::~Savepoint() {
  if (done_ || !db_.in_transaction()) return;
  try {
    rollback();
  } catch (const StorageError&) {
    // The enclosing Transaction's destructor rolls everything back.
  }
}

void Savepoint::release() {
  db_.cached("RELEASE " + name_)->run();
  done_ = true;
}

void Savepoint::rollback() {
  db_.cached("ROLLBACK TO " + name_)->run();
  db_.cached("RELEASE " + name_)->run();
  done_ = true;
}

}  // namespace d4gr::storage
