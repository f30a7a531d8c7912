// Test harness of the server tests: the real d4gr-server binary as a child
// process on 127.0.0.1 (ephemeral port, read from --port-file), and a real
// Beast HTTP / WebSocket client. Everything waits by polling with a deadline;
// nothing sleeps to synchronise.
//
// The storage backend: SQLite (a file in the server's temp dir) unless the
// environment says D4GR_TEST_BACKEND=postgresql. Then the first server_process
// of the test binary starts one private PostgreSQL server (tests/support/
// postgres_server.hpp: initdb in a temp dir, a loopback port), shared by every
// test of the process, and each server_process gets its own fresh database on
// it (CREATE DATABASE, dropped again in its destructor), so tests stay
// isolated; db() is then that database's postgresql:// URL, which both
// `d4gr-server serve --db` and `d4gr-server token create --db` take. A test
// that is about SQLite itself (a database file, a disk, `backup`) starts with
// D4GR_SKIP_ON_POSTGRESQL("why"): it is reported skipped, never passed.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace d4gr::test {

using nlohmann::json;

enum class backend { sqlite, postgresql };
// From D4GR_TEST_BACKEND (unset, "" or "sqlite"; "postgresql"); any other value aborts
// the run with a message rather than silently testing SQLite.
backend test_backend();
inline bool on_postgresql() { return test_backend() == backend::postgresql; }

#define D4GR_SKIP_ON_POSTGRESQL(reason) \
  if (::d4gr::test::on_postgresql()) GTEST_SKIP() << "SQLite only (D4GR_TEST_BACKEND=postgresql): " << (reason)

// Runs a command to completion; its stdout.
struct command_result {
  int exit_code = -1;
  std::string out;
};
command_result run_command(const std::vector<std::string>& argv);

class server_process {
 public:
  // A fresh temporary directory with its own database (on PostgreSQL: a fresh
  // database on the process's server, which is started on first use; throws when
  // it cannot be, so the test fails saying why).
  server_process();
  ~server_process();  // kills the server if still running, removes the directory (and the database)

  const std::string& dir() const { return dir_; }
  // The --db of this server: dir()/d4gr.db, or the postgresql:// URL of its database.
  std::string db() const;
  std::string log_path() const { return dir_ + "/server.log"; }

  // `d4gr-server token create` on this database; the printed secret.
  std::string create_token(const std::string& scope, const std::vector<std::string>& users = {});

  // Starts `d4gr-server serve` with the test defaults plus `extra` flags and
  // waits until /readyz answers. Returns false (with the log) on failure.
  // With `wait_ready` false it waits for /healthz only (a server that is up but not ready).
  bool start(const std::vector<std::string>& extra = {}, bool wait_ready = true);
  void kill_hard();             // SIGKILL, then reaps
  // SIGTERM; the exit code, or 99 when the server's log holds a sanitizer report.
  int terminate(std::chrono::seconds deadline = std::chrono::seconds(20));
  bool running() const { return pid_ > 0; }
  unsigned short port() const { return port_; }
  pid_t pid() const { return pid_; }
  std::string log() const;
  // The server's user + system CPU time so far, in seconds (from /proc).
  double cpu_seconds() const;
  // Applied to the next start(): RLIMIT_NOFILE (soft and hard) of the server.
  void set_descriptor_limit(int n) { fd_limit_ = n; }
  // Applied to the next start(): the database path (default dir()/d4gr.db).
  void set_db(std::string path) { db_override_ = std::move(path); }
  // Applied to the next start(): an environment variable of the server.
  void set_env(std::string name, std::string value) { env_[std::move(name)] = std::move(value); }

 private:
  std::string dir_;
  std::string db_override_;
  std::string pg_database_;  // on PostgreSQL: this server's database
  int fd_limit_ = 0;
  std::map<std::string, std::string> env_;
  pid_t pid_ = -1;
  unsigned short port_ = 0;
  int starts_ = 0;
};

struct http_result {
  int status = 0;
  std::map<std::string, std::string> headers;  // lower-case names
  std::string body;
  json json_body() const;
  std::string header(const std::string& name) const;
};

// Writes `bytes` verbatim to a fresh connection, then reads until the server
// closes or `timeout` passes: what the server sent. For requests a well-formed
// client cannot send (garbage request lines, raw paths, bad framing).
std::string raw_exchange(unsigned short port, const std::string& bytes,
                         std::chrono::milliseconds timeout = std::chrono::milliseconds(5000));
// The status of the first response in `raw` (0 when there is none).
int raw_status(const std::string& raw);
// The body of the first response in `raw` (after the blank line).
std::string raw_body(const std::string& raw);

// One keep-alive HTTP/1.1 connection.
class http_client {
 public:
  explicit http_client(unsigned short port);
  ~http_client();
  http_result request(const std::string& method, const std::string& target, const std::string& body = {},
                      const std::string& token = {}, const std::map<std::string, std::string>& headers = {});
  http_result get(const std::string& target, const std::string& token) { return request("GET", target, {}, token); }
  http_result post(const std::string& target, const json& body, const std::string& token) {
    return request("POST", target, body.dump(), token);
  }

 private:
  struct impl;
  std::unique_ptr<impl> impl_;
};

// One WebSocket connection.
class ws_client {
 public:
  // Connects and upgrades; `token` goes in Sec-WebSocket-Protocol as bearer.<token>
  // (or as access_token in the query when `query_token`).
  // `receive_buffer` > 0 shrinks the socket's receive buffer (a slow reader).
  ws_client(unsigned short port, const std::string& target, const std::string& token, bool query_token = false,
            int receive_buffer = 0);
  ~ws_client();
  bool connected() const;
  int handshake_status() const;  // the HTTP status when the upgrade was refused
  void send(const json& frame);
  void send_text(const std::string& text);
  // The next text frame, or nullopt on timeout / close (then close_code()).
  std::optional<json> read(std::chrono::milliseconds timeout = std::chrono::milliseconds(10000));
  int close_code() const;
  std::string close_reason() const;
  std::string last_error() const;  // why the last read ended
  void close();       // a clean close handshake
  void drop();        // cut the TCP connection without a close frame

 private:
  struct impl;
  std::unique_ptr<impl> impl_;
};

// Polls `cond` until it holds or the deadline passes.
template <class F>
bool eventually(F&& cond, std::chrono::milliseconds deadline = std::chrono::milliseconds(10000)) {
  const auto end = std::chrono::steady_clock::now() + deadline;
  while (std::chrono::steady_clock::now() < end) {
    if (cond()) return true;
    struct timespec ts{0, 5'000'000};
    nanosleep(&ts, nullptr);  // polling interval, not a synchronisation
  }
  return cond();
}

}  // namespace d4gr::test
