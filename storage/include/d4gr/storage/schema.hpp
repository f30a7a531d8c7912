// d4gr/storage/schema.hpp — the database schema and its versioned migrations.
//
// `PRAGMA user_version` holds the schema version; the `schema_migrations` table keeps a
// readable record (version, name) of each migration applied. Migrations are an ordered
// list; migrate() applies every one above the current version inside ONE write
// transaction (BEGIN IMMEDIATE, so two processes opening the same file cannot both
// migrate), and is a no-op on an up-to-date database. A database whose version is newer
// than this build knows is refused (errc::schema_too_new): an old binary must not write
// into a layout it does not understand.
//
// PostgreSQL has its own list with the same version numbers and meaning (the same
// tables, columns and rules in PostgreSQL's dialect: BIGINT, COLLATE "C" on keys so rows
// sort byte-wise as on SQLite, PL/pgSQL triggers), recorded in a `schema_version` table
// (version, name, applied_at); its migrate() holds a transaction-scoped advisory lock,
// so two processes starting on one database cannot both migrate, and DDL is
// transactional there, so a failed migration leaves nothing behind.
//
// To change the schema, append a Migration with the next version to BOTH lists; never
// edit a released one.
#pragma once

#include <span>
#include <string_view>

#include "d4gr/storage/sqlite.hpp"

namespace d4gr::storage {

class PgConnection;

struct Migration {
  int version;
  std::string_view name;
  std::string_view sql;  // one or more statements
};

std::span<const Migration> migrations() noexcept;
int latest_schema_version() noexcept;

// The database's PRAGMA user_version (0 for a fresh file).
int schema_version(Database& db);

// Brings `db` to latest_schema_version(). Throws StorageError (schema_too_new when the
// file is newer than this build). Returns the number of migrations applied.
int migrate(Database& db);
// Brings `db` up to `target_version` only (for tests and tools that need a database as an
// older d4gr left it). A no-op when the file is already at or above it.
int migrate_to(Database& db, int target_version);

// ---- PostgreSQL (the tables go into the first schema of the connection's search_path) ----
std::span<const Migration> postgres_migrations() noexcept;
// max(version) of `schema_version`; 0 when there is no such table yet.
int schema_version(PgConnection& db);
int migrate(PgConnection& db);
int migrate_to(PgConnection& db, int target_version);

}  // namespace d4gr::storage
