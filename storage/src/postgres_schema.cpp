// The PostgreSQL migrations: the same versions as schema.cpp, in PostgreSQL's dialect.
#include <array>
#include <string>

#include "d4gr/storage/error.hpp"
#include "d4gr/storage/postgres.hpp"
#include "d4gr/storage/schema.hpp"

namespace d4gr::storage {

namespace {

// Version 1: sessions, the append-only event log, hashed tokens (see schema.cpp).
// COLLATE "C" on the keys: ORDER BY id sorts byte-wise as on SQLite, whatever locale the
// database was created with. Triggers refuse UPDATE, DELETE and TRUNCATE of events.
constexpr std::string_view pg_migration_1 = R"sql(
CREATE TABLE sessions (
  id                 TEXT COLLATE "C" PRIMARY KEY CHECK (length(id) > 0),
  user_id            TEXT COLLATE "C" NOT NULL CHECK (length(user_id) > 0),
  domain             TEXT    NOT NULL,
  policy             TEXT    NOT NULL,
  seed               BIGINT  NOT NULL,
  sensor_reliability DOUBLE PRECISION NULL,
  status             TEXT    NOT NULL DEFAULT 'open' CHECK (status IN ('open', 'ended')),
  created_at_ms      BIGINT  NOT NULL,
  ended_at_ms        BIGINT  NULL,
  last_seq           BIGINT  NOT NULL DEFAULT 0 CHECK (last_seq >= 0),
  config             TEXT    NOT NULL DEFAULT '{}',
  CHECK ((status = 'open') = (ended_at_ms IS NULL))
);

CREATE INDEX sessions_by_user ON sessions (user_id, status);
CREATE INDEX sessions_by_status ON sessions (status, created_at_ms);

CREATE TABLE events (
  session_id TEXT COLLATE "C" NOT NULL REFERENCES sessions (id) ON DELETE RESTRICT ON UPDATE RESTRICT,
  seq        BIGINT  NOT NULL CHECK (seq >= 1),
  time_ms    BIGINT  NOT NULL,
  kind       TEXT    NOT NULL CHECK (length(kind) > 0),
  payload    TEXT    NOT NULL,
  PRIMARY KEY (session_id, seq)
);

CREATE FUNCTION d4gr_events_append_only() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
  RAISE EXCEPTION 'events are append-only: % is not allowed', TG_OP
    USING ERRCODE = 'restrict_violation';
END
$$;

CREATE TRIGGER events_no_update BEFORE UPDATE ON events
  FOR EACH ROW EXECUTE FUNCTION d4gr_events_append_only();
CREATE TRIGGER events_no_delete BEFORE DELETE ON events
  FOR EACH ROW EXECUTE FUNCTION d4gr_events_append_only();
CREATE TRIGGER events_no_truncate BEFORE TRUNCATE ON events
  FOR EACH STATEMENT EXECUTE FUNCTION d4gr_events_append_only();

CREATE TABLE tokens (
  id            TEXT COLLATE "C" PRIMARY KEY CHECK (length(id) > 0),
  hash          TEXT COLLATE "C" NOT NULL UNIQUE CHECK (length(hash) = 64),
  scope         TEXT    NOT NULL CHECK (scope IN ('admin', 'device', 'caregiver')),
  created_at_ms BIGINT  NOT NULL,
  revoked_at_ms BIGINT  NULL,
  label         TEXT    NOT NULL DEFAULT ''
);

CREATE TABLE token_users (
  token_id TEXT COLLATE "C" NOT NULL REFERENCES tokens (id) ON DELETE CASCADE,
  user_id  TEXT COLLATE "C" NOT NULL CHECK (length(user_id) > 0),
  PRIMARY KEY (token_id, user_id)
);

CREATE INDEX token_users_by_user ON token_users (user_id);
)sql";

// Version 2: content-addressed domain documents, sessions.domain_sha256, the write probe.
constexpr std::string_view pg_migration_2 = R"sql(
CREATE TABLE domain_documents (
  sha256        TEXT COLLATE "C" PRIMARY KEY CHECK (length(sha256) = 64),
  name          TEXT    NOT NULL,
  document      TEXT    NOT NULL,
  created_at_ms BIGINT  NOT NULL
);

CREATE FUNCTION d4gr_domain_documents_immutable() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
  RAISE EXCEPTION 'domain documents are content-addressed: UPDATE is not allowed'
    USING ERRCODE = 'restrict_violation';
END
$$;

CREATE TRIGGER domain_documents_no_update BEFORE UPDATE ON domain_documents
  FOR EACH ROW EXECUTE FUNCTION d4gr_domain_documents_immutable();

ALTER TABLE sessions ADD COLUMN domain_sha256 TEXT COLLATE "C" NULL
  REFERENCES domain_documents (sha256);

CREATE TABLE write_probe (
  id     INTEGER PRIMARY KEY CHECK (id = 1),
  writes BIGINT  NOT NULL
);
)sql";

// Version 3: replicas with leases, sessions.owner_id (see schema.cpp).
constexpr std::string_view pg_migration_3 = R"sql(
CREATE TABLE replicas (
  id              TEXT COLLATE "C" PRIMARY KEY CHECK (length(id) > 0),
  address         TEXT   NOT NULL,
  instance        TEXT   NOT NULL CHECK (length(instance) > 0),
  started_at_ms   BIGINT NOT NULL,
  heartbeat_at_ms BIGINT NOT NULL,
  lease_until_ms  BIGINT NOT NULL
);

ALTER TABLE sessions ADD COLUMN owner_id TEXT COLLATE "C" NULL;

CREATE INDEX sessions_by_owner ON sessions (owner_id) WHERE status = 'open';
)sql";

constexpr std::array<Migration, 3> all_pg_migrations{{
    {1, "sessions, append-only events, hashed tokens", pg_migration_1},
    {2, "domain document versions, sessions.domain_sha256, write probe", pg_migration_2},
    {3, "replicas with leases, sessions.owner_id", pg_migration_3},
}};

constexpr const char* bookkeeping_sql = R"sql(
CREATE TABLE IF NOT EXISTS schema_version (
  version    INTEGER PRIMARY KEY,
  name       TEXT        NOT NULL,
  applied_at TIMESTAMPTZ NOT NULL DEFAULT now()
)
)sql";

// One key for every d4gr database: migrations of two processes never interleave.
constexpr const char* migration_lock_sql = "SELECT pg_advisory_xact_lock(1681143922)";

[[noreturn]] void refuse_newer(int found) {
  throw StorageError(errc::schema_too_new, 0,
                     "database schema version " + std::to_string(found) +
                         " is newer than this build of d4gr supports (" +
                         std::to_string(latest_schema_version()) +
                         "); refusing to open it (upgrade d4gr or restore an older backup)");
}

}  // namespace

std::span<const Migration> postgres_migrations() noexcept { return all_pg_migrations; }

int schema_version(PgConnection& db) {
  // to_regclass resolves through search_path, as the unqualified names do.
  const PgResult found = db.query("SELECT to_regclass('schema_version') IS NOT NULL");
  if (found.rows() == 0 || !found.boolean(0, 0)) return 0;
  const PgResult version = db.query("SELECT coalesce(max(version), 0) FROM schema_version");
  return static_cast<int>(version.int64(0, 0));
}

int migrate(PgConnection& db) { return migrate_to(db, latest_schema_version()); }

int migrate_to(PgConnection& db, int target_version) {
  static_assert(all_pg_migrations.size() == 3, "keep the PostgreSQL list in step with SQLite's");
  const int before = schema_version(db);
  if (before > latest_schema_version()) refuse_newer(before);
  if (before >= target_version) return 0;

  PgTransaction tx(db);
  db.exec(migration_lock_sql);
  db.exec(bookkeeping_sql);
  const int current = schema_version(db);  // re-read under the lock
  if (current > latest_schema_version()) refuse_newer(current);
  int applied = 0;
  for (const Migration& m : all_pg_migrations) {
    if (m.version <= current || m.version > target_version) continue;
    db.exec(std::string(m.sql));
    db.query("INSERT INTO schema_version (version, name) VALUES ($1, $2)",
             PgParams{}.int64(m.version).text(m.name));
    ++applied;
  }
  tx.commit();
  return applied;
}

}  // namespace d4gr::storage
