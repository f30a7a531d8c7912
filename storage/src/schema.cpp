#include "d4gr/storage/schema.hpp"

#include <array>
#include <string>

#include "d4gr/storage/error.hpp"

namespace d4gr::storage {

namespace {

// Version 1: sessions, the append-only event log, hashed tokens.
//
// STRICT tables make SQLite enforce the declared column types. The events table is
// append-only: triggers abort every UPDATE and DELETE, so even a hand-typed SQL
// statement cannot rewrite a session's history. A session with events cannot be
// deleted (ON DELETE RESTRICT); token users go with their token (ON DELETE CASCADE).
constexpr std::string_view migration_1 = R"sql(
CREATE TABLE sessions (
  id                 TEXT    PRIMARY KEY NOT NULL CHECK (length(id) > 0),
  user_id            TEXT    NOT NULL CHECK (length(user_id) > 0),
  domain             TEXT    NOT NULL,
  policy             TEXT    NOT NULL,
  seed               INTEGER NOT NULL,
  sensor_reliability REAL    NULL,
  status             TEXT    NOT NULL DEFAULT 'open' CHECK (status IN ('open', 'ended')),
  created_at_ms      INTEGER NOT NULL,
  ended_at_ms        INTEGER NULL,
  last_seq           INTEGER NOT NULL DEFAULT 0 CHECK (last_seq >= 0),
  config             TEXT    NOT NULL DEFAULT '{}',
  CHECK ((status = 'open') = (ended_at_ms IS NULL))
) STRICT;

CREATE INDEX sessions_by_user ON sessions (user_id, status);
CREATE INDEX sessions_by_status ON sessions (status, created_at_ms);

CREATE TABLE events (
  session_id TEXT    NOT NULL REFERENCES sessions (id) ON DELETE RESTRICT ON UPDATE RESTRICT,
  seq        INTEGER NOT NULL CHECK (seq >= 1),
  time_ms    INTEGER NOT NULL,
  kind       TEXT    NOT NULL CHECK (length(kind) > 0),
  payload    TEXT    NOT NULL,
  PRIMARY KEY (session_id, seq)
) STRICT;

CREATE TRIGGER events_no_update BEFORE UPDATE ON events
BEGIN
  SELECT RAISE(ABORT, 'events are append-only: UPDATE is not allowed');
END;

CREATE TRIGGER events_no_delete BEFORE DELETE ON events
BEGIN
  SELECT RAISE(ABORT, 'events are append-only: DELETE is not allowed');
END;

CREATE TABLE tokens (
  id            TEXT    PRIMARY KEY NOT NULL CHECK (length(id) > 0),
  hash          TEXT    NOT NULL UNIQUE CHECK (length(hash) = 64),
  scope         TEXT    NOT NULL CHECK (scope IN ('admin', 'device', 'caregiver')),
  created_at_ms INTEGER NOT NULL,
  revoked_at_ms INTEGER NULL,
  label         TEXT    NOT NULL DEFAULT ''
) STRICT;

CREATE TABLE token_users (
  token_id TEXT NOT NULL REFERENCES tokens (id) ON DELETE CASCADE,
  user_id  TEXT NOT NULL CHECK (length(user_id) > 0),
  PRIMARY KEY (token_id, user_id)
) STRICT;

CREATE INDEX token_users_by_user ON token_users (user_id);
)sql";

// Version 2: the exact domain a session started with, and the store's write probe.
//
// domain_documents is content-addressed (sha256 = SHA-256 hex of `document`), so the same
// text is stored once and a row never changes. sessions.domain_sha256 points at it (NULL
// for sessions created before version 2, or without a stored document); the foreign key
// makes a session that names a missing document impossible. write_probe is the one-row
// table the writer's background probe updates to find out whether the disk takes writes
// again (writer.hpp).
constexpr std::string_view migration_2 = R"sql(
CREATE TABLE domain_documents (
  sha256        TEXT    PRIMARY KEY NOT NULL CHECK (length(sha256) = 64),
  name          TEXT    NOT NULL,
  document      TEXT    NOT NULL,
  created_at_ms INTEGER NOT NULL
) STRICT;

CREATE TRIGGER domain_documents_no_update BEFORE UPDATE ON domain_documents
BEGIN
  SELECT RAISE(ABORT, 'domain documents are content-addressed: UPDATE is not allowed');
END;

ALTER TABLE sessions ADD COLUMN domain_sha256 TEXT NULL REFERENCES domain_documents (sha256);

CREATE TABLE write_probe (
  id     INTEGER PRIMARY KEY NOT NULL CHECK (id = 1),
  writes INTEGER NOT NULL
) STRICT;
)sql";

// Version 3: replicas sharing a database, and the owner of each open session.
//
// A replica's lease is renewed by heartbeat (lease_until_ms, the database's clock);
// sessions.owner_id names the one replica that may append to the session (NULL: nobody,
// any replica may claim it). No foreign key: a replica's row may be replaced by its next
// start, and the owner of a session outlives its lease until someone takes over.
constexpr std::string_view migration_3 = R"sql(
CREATE TABLE replicas (
  id              TEXT    PRIMARY KEY NOT NULL CHECK (length(id) > 0),
  address         TEXT    NOT NULL,
  instance        TEXT    NOT NULL CHECK (length(instance) > 0),
  started_at_ms   INTEGER NOT NULL,
  heartbeat_at_ms INTEGER NOT NULL,
  lease_until_ms  INTEGER NOT NULL
) STRICT;

ALTER TABLE sessions ADD COLUMN owner_id TEXT NULL;

CREATE INDEX sessions_by_owner ON sessions (owner_id) WHERE status = 'open';
)sql";

constexpr std::array<Migration, 3> all_migrations{{
    {1, "sessions, append-only events, hashed tokens", migration_1},
    {2, "domain document versions, sessions.domain_sha256, write probe", migration_2},
    {3, "replicas with leases, sessions.owner_id", migration_3},
}};

// The bookkeeping table is created outside the numbered list so that it exists before
// the first migration is recorded.
constexpr std::string_view bookkeeping_sql = R"sql(
CREATE TABLE IF NOT EXISTS schema_migrations (
  version INTEGER PRIMARY KEY NOT NULL,
  name    TEXT    NOT NULL
) STRICT;
)sql";

[[noreturn]] void refuse_newer(int found) {
  throw StorageError(errc::schema_too_new, 0,
                     "database schema version " + std::to_string(found) +
                         " is newer than this build of d4gr supports (" +
                         std::to_string(latest_schema_version()) +
                         "); refusing to open it (upgrade d4gr or restore an older backup)");
}

}  // namespace

std::span<const Migration> migrations() noexcept { return all_migrations; }

int latest_schema_version() noexcept { return all_migrations.back().version; }

int schema_version(Database& db) {
  return static_cast<int>(db.query_int64("PRAGMA user_version"));
}

int migrate(Database& db) { return migrate_to(db, latest_schema_version()); }

int migrate_to(Database& db, int target_version) {
  // Fast path without a write lock: an up-to-date database is left untouched.
  const int before = schema_version(db);
  if (before > latest_schema_version()) refuse_newer(before);
  if (before >= target_version) return 0;

  Transaction tx(db, Transaction::Mode::immediate);
  const int current = schema_version(db);  // re-read under the write lock
  if (current > latest_schema_version()) refuse_newer(current);
  int applied = 0;
  db.exec(std::string(bookkeeping_sql));
  for (const Migration& m : all_migrations) {
    if (m.version <= current || m.version > target_version) continue;
    db.exec(std::string(m.sql));
    Statement record(db, "INSERT INTO schema_migrations (version, name) VALUES (?1, ?2)");
    record.bind_int64(1, m.version).bind_text(2, m.name).run();
    // PRAGMA takes no bound parameters; the version is an integer we control.
    db.exec("PRAGMA user_version = " + std::to_string(m.version));
    ++applied;
  }
  tx.commit();
  return applied;
}

}  // namespace d4gr::storage
