// The storage backends a test runs on, and a fresh place for a test's databases on each.
//
// Backend-agnostic tests are value-parameterized on Backend and instantiated with
// D4GR_ON_BOTH_BACKENDS(Fixture): "Backends/Fixture.Test/sqlite" and ".../postgresql".
// TestDatabase gives each test its own databases: files in a TempDir (SQLite) or fresh
// schemas on the run's PostgreSQL server (tests/support/postgres_server.hpp). Without a
// running server a PostgreSQL test fails (location() throws with the reason), it is never
// skipped.
#pragma once

#include <gtest/gtest.h>

#include <map>
#include <memory>
#include <stdexcept>
#include <string>

#include "d4gr/storage/postgres.hpp"
#include "d4gr/storage/sqlite.hpp"
#include "support/postgres_server.hpp"
#include "temp_dir.hpp"

namespace d4gr::storage::test {

using test_support::PostgresServer;
using test_support::postgres_server;

enum class Backend { sqlite, postgresql };

inline std::string backend_name(const ::testing::TestParamInfo<Backend>& info) {
  return info.param == Backend::sqlite ? "sqlite" : "postgresql";
}

#define D4GR_ON_BOTH_BACKENDS(fixture)                                                        \
  INSTANTIATE_TEST_SUITE_P(Backends, fixture,                                                 \
                           ::testing::Values(::d4gr::storage::test::Backend::sqlite,          \
                                             ::d4gr::storage::test::Backend::postgresql),     \
                           ::d4gr::storage::test::backend_name)

// Holds the write lock from another connection, so the store's writer blocks in its next
// transaction until release(): SQLite BEGIN IMMEDIATE; PostgreSQL LOCK TABLE events (the
// writer blocks at its first INSERT).
class WriteBlocker {
 public:
  virtual ~WriteBlocker() = default;
  virtual void release() = 0;
};

class TestDatabase {
 public:
  explicit TestDatabase(Backend backend) : backend_(backend) {}

  Backend backend() const noexcept { return backend_; }
  bool postgres() const noexcept { return backend_ == Backend::postgresql; }

  // Where Store::open finds the database `name` of this test (the same one every time).
  std::string location(const std::string& name = "d4gr") {
    if (backend_ == Backend::sqlite) return dir_.file(name + ".db");
    auto it = schemas_.find(name);
    if (it == schemas_.end()) {
      PostgresServer* server = postgres_server();
      if (server == nullptr || !server->running()) {
        throw std::runtime_error(
            "no PostgreSQL server for this test: " +
            (server == nullptr ? std::string("the test environment did not start one")
                               : server->error()));
      }
      it = schemas_.emplace(name, server->url(server->fresh_schema(name))).first;
    }
    return it->second;
  }

  // Runs SQL on database `name` directly, not through Store (one text per dialect).
  void exec(const std::string& name, const std::string& sqlite_sql, const std::string& pg_sql) {
    if (backend_ == Backend::sqlite) {
      Database raw(location(name), OpenMode::read_write);
      raw.exec(sqlite_sql);
    } else {
      PgConnection raw(location(name));
      raw.exec(pg_sql);
    }
  }

  std::int64_t query_int64(const std::string& name, const std::string& sqlite_sql,
                           const std::string& pg_sql) {
    if (backend_ == Backend::sqlite) {
      Database raw(location(name), OpenMode::read_write);
      return raw.query_int64(sqlite_sql);
    }
    PgConnection raw(location(name));
    return std::stoll(raw.query_text(pg_sql));
  }

  std::unique_ptr<WriteBlocker> block_writes(const std::string& name = "d4gr") {
    if (backend_ == Backend::sqlite) {
      struct Sqlite final : WriteBlocker {
        explicit Sqlite(const std::string& path) : db(path, OpenMode::read_write) {
          db.exec("BEGIN IMMEDIATE");
        }
        void release() override { db.exec("ROLLBACK"); }
        Database db;
      };
      return std::make_unique<Sqlite>(location(name));
    }
    struct Postgres final : WriteBlocker {
      explicit Postgres(const std::string& url) : db(url) {
        db.exec("BEGIN; LOCK TABLE events IN EXCLUSIVE MODE");
      }
      void release() override { db.exec("ROLLBACK"); }
      PgConnection db;
    };
    return std::make_unique<Postgres>(location(name));
  }

 private:
  Backend backend_;
  TempDir dir_;
  std::map<std::string, std::string> schemas_;  // name -> URL
};

}  // namespace d4gr::storage::test
