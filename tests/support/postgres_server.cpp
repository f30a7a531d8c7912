#include "postgres_server.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <pwd.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <sstream>

#include "d4gr/storage/error.hpp"
#include "d4gr/storage/postgres.hpp"

namespace d4gr::test_support {

using storage::PgConnection;
using storage::StorageError;

namespace {

PostgresServer* the_server = nullptr;  // set once by the binary's main, read by the tests

std::filesystem::path find_bindir() {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (const char* env = ::getenv("D4GR_PG_BINDIR"); env != nullptr && *env != '\0') {
    return fs::exists(fs::path(env) / "initdb", ec) ? fs::path(env) : fs::path();
  }
  if (FILE* p = ::popen("pg_config --bindir 2>/dev/null", "r")) {
    char line[4096] = {};
    const bool got = ::fgets(line, sizeof line, p) != nullptr;
    ::pclose(p);
    std::string dir = got ? line : "";
    while (!dir.empty() && (dir.back() == '\n' || dir.back() == ' ')) dir.pop_back();
    if (!dir.empty() && fs::exists(fs::path(dir) / "initdb", ec)) return dir;
  }
  // pg_config comes with libpq-dev and may name another version than the server's.
  std::vector<fs::path> found;
  for (const auto& entry : fs::directory_iterator("/usr/lib/postgresql", ec)) {
    if (fs::exists(entry.path() / "bin" / "initdb", ec)) found.push_back(entry.path() / "bin");
  }
  std::sort(found.begin(), found.end(), [](const fs::path& a, const fs::path& b) {
    return std::atoi(a.parent_path().filename().c_str()) < std::atoi(b.parent_path().filename().c_str());
  });
  return found.empty() ? fs::path() : found.back();
}

// A port nobody listens on right now (the kernel picks it; a race with another process
// taking it before PostgreSQL does only makes start() fail, and it retries).
int free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return 0;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  socklen_t len = sizeof addr;
  int port = 0;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0 &&
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0) {
    port = ntohs(addr.sin_port);
  }
  ::close(fd);
  return port;
}

}  // namespace

PostgresServer* postgres_server() noexcept { return the_server; }
void set_postgres_server(PostgresServer* server) noexcept { the_server = server; }

PostgresServer::~PostgresServer() { stop(); }

bool PostgresServer::run(const std::vector<std::string>& argv_in, bool as_user) {
  std::vector<std::string> argv;
  if (as_user && !user_.empty()) argv = {"/usr/sbin/runuser", "-u", user_, "--"};
  argv.insert(argv.end(), argv_in.begin(), argv_in.end());
  std::vector<char*> args;
  for (std::string& a : argv) args.push_back(a.data());
  args.push_back(nullptr);
  const std::string log = (dir_ / "commands.log").string();
  const int out = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (out < 0) return false;
  const pid_t child = ::fork();
  if (child == 0) {
    // Only async-signal-safe calls between fork and exec (the parent may have threads).
    ::dup2(out, 1);
    ::dup2(out, 2);
    const int null_in = ::open("/dev/null", O_RDONLY);
    if (null_in >= 0) ::dup2(null_in, 0);
    ::chdir("/");
    ::execv(args[0], args.data());
    ::_exit(127);
  }
  ::close(out);
  if (child < 0) return false;
  int status = 0;
  while (::waitpid(child, &status, 0) < 0 && errno == EINTR) {
  }
  return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

std::string PostgresServer::log_tail() const {
  std::string out;
  for (const char* name : {"commands.log", "server.log"}) {
    std::ifstream in(dir_ / name);
    std::stringstream text;
    text << in.rdbuf();
    std::string s = text.str();
    if (s.size() > 2000) s = "..." + s.substr(s.size() - 2000);
    out += std::string("\n--- ") + name + " ---\n" + s;
  }
  return out;
}

bool PostgresServer::start() {
  namespace fs = std::filesystem;
  bindir_ = find_bindir();
  if (bindir_.empty()) {
    error_ =
        "PostgreSQL server binaries not found (initdb, pg_ctl): install Debian's `postgresql` "
        "package (tools/install-deps.sh does), or set D4GR_PG_BINDIR";
    return false;
  }
  if (::geteuid() == 0) {
    // PostgreSQL refuses to run as root.
    const char* env = ::getenv("D4GR_TEST_PG_USER");
    if (env != nullptr && *env != '\0') {
      user_ = env;
    } else {
      user_ = ::getpwnam("postgres") != nullptr ? "postgres" : "nobody";
    }
    if (::getpwnam(user_.c_str()) == nullptr) {
      error_ = "no user '" + user_ + "' to run the test PostgreSQL server as";
      return false;
    }
  }
  std::string pattern = (fs::temp_directory_path() / "d4gr-pg-XXXXXX").string();
  if (::mkdtemp(pattern.data()) == nullptr) {
    error_ = "mkdtemp failed";
    return false;
  }
  dir_ = pattern;
  if (!user_.empty()) {
    const passwd* pw = ::getpwnam(user_.c_str());
    if (::chown(dir_.c_str(), pw->pw_uid, pw->pw_gid) != 0) {
      error_ = "cannot chown " + dir_.string() + " to " + user_ + ": " + std::strerror(errno);
      return false;
    }
  }
  // The watchdog: `cat` returns when the last write end of the pipe closes, i.e. when
  // this process ends however it ends; then the server and the directory go.
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) {
    error_ = "pipe2 failed";
    return false;
  }
  const std::string pg_ctl = (bindir_ / "pg_ctl").string();
  const std::string data = (dir_ / "data").string();
  std::string script = "cat >/dev/null; ";
  script += user_.empty() ? "" : "/usr/sbin/runuser -u \"$3\" -- ";
  script += "\"$1\" -D \"$2\" -m immediate -s stop >/dev/null 2>&1; rm -rf \"$4\"";
  std::vector<std::string> wargv = {"/bin/sh", "-c", script, "d4gr-pg-watchdog", pg_ctl, data,
                                    user_.empty() ? "-" : user_, dir_.string()};
  std::vector<char*> wargs;
  for (std::string& a : wargv) wargs.push_back(a.data());
  wargs.push_back(nullptr);
  const pid_t watchdog = ::fork();
  if (watchdog == 0) {
    ::dup2(fds[0], 0);  // dup2 clears O_CLOEXEC on the copy: the shell keeps its stdin
    ::setsid();         // not killed with our process group (e.g. by ctest's timeout)
    ::execv(wargs[0], wargs.data());
    ::_exit(127);
  }
  ::close(fds[0]);
  if (watchdog < 0) {
    ::close(fds[1]);
    error_ = "fork failed";
    return false;
  }
  watchdog_fd_ = fds[1];

  // -N: initdb's own files need no fsync (the directory is thrown away); the server
  // itself runs with fsync on, which is what the durability tests rely on.
  if (!run({(bindir_ / "initdb").string(), "-D", data, "-U", "d4gr", "-A", "trust", "-E", "UTF8",
            "--locale=C.UTF-8", "-N"})) {
    error_ = "initdb failed" + log_tail();
    return false;
  }
  for (int attempt = 0; attempt < 3 && !running_; ++attempt) {
    port_ = free_port();
    running_ = port_ != 0 && start_server();
  }
  if (!running_) {
    error_ = "pg_ctl start failed" + log_tail();
    return false;
  }
  try {
    PgConnection admin("postgresql://d4gr@127.0.0.1:" + std::to_string(port_) + "/postgres");
    admin.exec("CREATE DATABASE d4gr_test");
  } catch (const StorageError& e) {
    error_ = std::string("CREATE DATABASE failed: ") + e.what();
    stop();
    return false;
  }
  return true;
}

bool PostgresServer::start_server() {
  const std::string options = "-c listen_addresses=127.0.0.1 -p " + std::to_string(port_) + " -k " +
                              dir_.string() + " -c fsync=on -c max_connections=200";
  return run({(bindir_ / "pg_ctl").string(), "-D", (dir_ / "data").string(), "-l",
              (dir_ / "server.log").string(), "-w", "-t", "120", "-s", "-o", options, "start"});
}

bool PostgresServer::kill_immediately() {
  return run({(bindir_ / "pg_ctl").string(), "-D", (dir_ / "data").string(), "-m", "immediate",
              "-w", "-s", "stop"});
}

bool PostgresServer::start_again() { return start_server(); }

void PostgresServer::stop() noexcept {
  if (running_) {
    run({(bindir_ / "pg_ctl").string(), "-D", (dir_ / "data").string(), "-m", "fast", "-w", "-s",
         "stop"});
    running_ = false;
  }
  if (!dir_.empty()) {
    std::error_code ignored;
    std::filesystem::remove_all(dir_, ignored);
    dir_.clear();
  }
  if (watchdog_fd_ >= 0) {
    ::close(watchdog_fd_);  // the watchdog finds nothing left to do and exits
    watchdog_fd_ = -1;
  }
}

std::string PostgresServer::url(const std::string& schema) const {
  std::string out = "postgresql://d4gr@127.0.0.1:" + std::to_string(port_) + "/d4gr_test";
  if (!schema.empty()) out += "?options=-csearch_path%3D" + schema;
  return out;
}

namespace {

// "t17_" + the hint in [a-z0-9_], at most 60 characters: a plain SQL identifier.
std::string identifier(const std::string& prefix, std::uint64_t n, const std::string& hint) {
  std::string name = prefix + std::to_string(n) + "_";
  for (char c : hint) {
    const bool plain = (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_';
    name += plain ? c : (c >= 'A' && c <= 'Z') ? static_cast<char>(c - 'A' + 'a') : '_';
  }
  return name.substr(0, 60);
}

}  // namespace

std::string PostgresServer::fresh_schema(const std::string& hint) {
  const std::string name = identifier("t", ++schemas_, hint);
  PgConnection admin(url());
  // An identifier cannot be a parameter; `name` is made of [a-z0-9_] above.
  admin.exec("CREATE SCHEMA \"" + name + "\"");
  return name;
}

}  // namespace d4gr::test_support

namespace d4gr::test_support {

std::string PostgresServer::database_url(const std::string& database) const {
  return "postgresql://d4gr@127.0.0.1:" + std::to_string(port_) + "/" + database;
}

std::string PostgresServer::fresh_database(const std::string& hint) {
  const std::string name = identifier("d", ++databases_, hint);
  PgConnection admin(database_url("postgres"));
  // An identifier cannot be a parameter; `name` is made of [a-z0-9_] above.
  admin.exec("CREATE DATABASE \"" + name + "\"");
  return name;
}

void PostgresServer::drop_database(const std::string& database) noexcept {
  if (!running_ || database.empty()) return;
  try {
    PgConnection admin(database_url("postgres"));
    admin.exec("DROP DATABASE IF EXISTS \"" + database + "\" WITH (FORCE)");
  } catch (const std::exception&) {
    // Best effort: the whole cluster goes at stop() anyway.
  }
}

}  // namespace d4gr::test_support
