// A throwaway PostgreSQL server for one run of a test binary, started by the tests
// (d4gr_test_support: the storage tests and the server tests share it).
//
// Debian's `postgresql` package (tools/install-deps.sh): initdb in a fresh temp dir, owned
// by a non-root user when the tests run as root (PostgreSQL refuses to run as root;
// $D4GR_TEST_PG_USER, else `postgres`, which the package creates, else `nobody`), via
// `runuser -u USER --`; pg_ctl start on a free loopback port (listen_addresses=127.0.0.1,
// the socket in the temp dir, fsync on); one database, d4gr_test. Each storage test gets
// its own schema in it (fresh_schema), which is much cheaper than a database per test; a
// server test gets its own database (fresh_database: what a deployment has).
//
// The server is stopped and its directory removed by stop() — and also if the test
// process dies without calling it: a watchdog shell, started first, waits for the
// process's end (EOF on a pipe only this process holds) and then stops the server with
// `pg_ctl stop -m immediate` and removes the directory.
//
// Binaries: $D4GR_PG_BINDIR, else `pg_config --bindir`, else the newest
// /usr/lib/postgresql/*/bin. Missing binaries are a failure with a clear message, never a
// skip: CI installs them.
#pragma once

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace d4gr::test_support {

class PostgresServer {
 public:
  PostgresServer() = default;
  ~PostgresServer();  // stop()
  PostgresServer(const PostgresServer&) = delete;
  PostgresServer& operator=(const PostgresServer&) = delete;

  // initdb + start + CREATE DATABASE. Returns false and sets error() on failure.
  bool start();
  // Fast shutdown, then the directory goes. Idempotent.
  void stop() noexcept;

  bool running() const noexcept { return running_; }
  const std::string& error() const noexcept { return error_; }

  // The server dies as in a crash or power cut (pg_ctl stop -m immediate: no checkpoint,
  // connections cut), then comes back on the same port with crash recovery.
  bool kill_immediately();
  bool start_again();

  // postgresql://d4gr@127.0.0.1:PORT/d4gr_test, optionally with search_path=schema.
  std::string url(const std::string& schema = {}) const;
  // Creates a new empty schema, unique within this run ("t17_name"), and returns its name.
  std::string fresh_schema(const std::string& hint);
  // Creates a new empty database, unique within this run ("d17_name"), and returns its name;
  // database_url(name) reaches it. drop_database ends its connections first (WITH FORCE).
  std::string fresh_database(const std::string& hint);
  std::string database_url(const std::string& database) const;
  void drop_database(const std::string& database) noexcept;
  int port() const noexcept { return port_; }

 private:
  // Runs argv (as the server's user when root); output goes to the log. true on exit 0.
  bool run(const std::vector<std::string>& argv, bool as_user = true);
  bool start_server();
  std::string log_tail() const;

  bool running_ = false;
  std::string error_;
  std::filesystem::path dir_;
  std::filesystem::path bindir_;
  std::string user_;  // empty: not root, run as ourselves
  int port_ = 0;
  int watchdog_fd_ = -1;  // write end of the watchdog's pipe
  std::atomic<std::uint64_t> schemas_{0};
  std::atomic<std::uint64_t> databases_{0};
};

// The server of this test binary run, set by the binary (the storage tests' gtest
// environment, main.cpp, when a selected test needs PostgreSQL); nullptr when none.
PostgresServer* postgres_server() noexcept;
void set_postgres_server(PostgresServer* server) noexcept;

}  // namespace d4gr::test_support

// The name it had in tests/storage (tests/server/replica_test.cpp still uses it).
namespace d4gr::storage::test {
using test_support::PostgresServer;
}  // namespace d4gr::storage::test
