#include "harness.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <stdexcept>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <gtest/gtest.h>

#include "support/postgres_server.hpp"

namespace d4gr::test {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;
namespace fs = std::filesystem;

namespace {

// Runs the io_context until `done` (each op has its own tcp_stream deadline).
void run_until(net::io_context& ioc, const bool& done) {
  ioc.restart();
  while (!done && ioc.run_one() > 0) {
  }
}

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// The process's PostgreSQL server, started by the first server_process that needs it and
// stopped at exit (a watchdog stops it if the process dies first).
test_support::PostgresServer& shared_postgres() {
  static std::mutex mutex;
  static test_support::PostgresServer server;
  static bool tried = false;
  std::lock_guard<std::mutex> lock(mutex);
  if (!tried) {
    tried = true;
    const auto t0 = std::chrono::steady_clock::now();
    if (server.start()) {
      const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - t0);
      std::fprintf(stderr, "[harness] private PostgreSQL on 127.0.0.1:%d (started in %lld ms)\n", server.port(),
                   static_cast<long long>(ms.count()));
    }
  }
  if (!server.running())
    throw std::runtime_error("D4GR_TEST_BACKEND=postgresql, but the test PostgreSQL server did not start: " +
                             server.error());
  return server;
}

// A hint for the database name: the running test's name, else its suite's.
std::string database_hint() {
  const auto* unit = ::testing::UnitTest::GetInstance();
  if (const auto* info = unit->current_test_info()) return info->name();
  if (const auto* suite = unit->current_test_suite()) return suite->name();
  return "server";
}

}  // namespace

backend test_backend() {
  static const backend chosen = [] {
    const char* env = std::getenv("D4GR_TEST_BACKEND");
    if (env == nullptr || *env == '\0' || std::strcmp(env, "sqlite") == 0) return backend::sqlite;
    if (std::strcmp(env, "postgresql") == 0) return backend::postgresql;
    std::fprintf(stderr, "D4GR_TEST_BACKEND=%s: expected sqlite or postgresql\n", env);
    std::abort();
  }();
  return chosen;
}

command_result run_command(const std::vector<std::string>& argv) {
  int fds[2];
  if (pipe(fds) != 0) return {};
  pid_t pid = fork();
  if (pid == 0) {
    dup2(fds[1], 1);
    close(fds[0]);
    close(fds[1]);
    int devnull = open("/dev/null", O_WRONLY);
    if (devnull >= 0) dup2(devnull, 2);
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  close(fds[1]);
  command_result r;
  char buf[4096];
  ssize_t n;
  while ((n = read(fds[0], buf, sizeof buf)) > 0) r.out.append(buf, static_cast<std::size_t>(n));
  close(fds[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

// ---- server_process ----

server_process::server_process() {
  std::string tmpl = (fs::temp_directory_path() / "d4gr-server-test-XXXXXX").string();
  std::vector<char> buf(tmpl.begin(), tmpl.end());
  buf.push_back('\0');
  dir_ = mkdtemp(buf.data());
  if (on_postgresql()) pg_database_ = shared_postgres().fresh_database(database_hint());
}

server_process::~server_process() {
  if (pid_ > 0) kill_hard();
  std::error_code ec;
  if (!std::getenv("D4GR_KEEP_TEST_DIRS")) {
    fs::remove_all(dir_, ec);
    if (!pg_database_.empty()) {
      try {
        shared_postgres().drop_database(pg_database_);
      } catch (const std::exception&) {
        // The server is gone already; its directory (and the database) go at exit.
      }
    }
  }
}

std::string server_process::db() const {
  if (!db_override_.empty()) return db_override_;
  if (!pg_database_.empty()) return shared_postgres().database_url(pg_database_);
  return dir_ + "/d4gr.db";
}

std::string server_process::create_token(const std::string& scope, const std::vector<std::string>& users) {
  std::vector<std::string> argv{D4GR_SERVER_BIN, "token", "create", "--db", db(), "--scope", scope};
  for (const auto& u : users) {
    argv.push_back("--user");
    argv.push_back(u);
  }
  auto r = run_command(argv);
  std::string out = r.out;
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  return r.exit_code == 0 ? out : std::string();
}

bool server_process::start(const std::vector<std::string>& extra, bool wait_ready) {
  const std::string port_file = dir_ + "/port";
  std::error_code ec;
  fs::remove(port_file, ec);
  // A private copy of the domains: PUT /v1/domains writes there, never into the tree.
  const std::string domains = dir_ + "/domains";
  if (!fs::exists(domains)) {
    fs::create_directories(domains);
    for (const auto& e : fs::directory_iterator(D4GR_SOURCE_DIR "/domains"))
      if (e.is_regular_file() && e.path().extension() == ".json") fs::copy_file(e.path(), domains / e.path().filename());
  }
  std::vector<std::string> argv{D4GR_SERVER_BIN, "serve",  "--bind",      "127.0.0.1", "--port",    "0",
                                "--port-file",   port_file, "--db",       db(),        "--domains", domains,
                                "--workers",     "2",       "--threads",  "2"};
  argv.insert(argv.end(), extra.begin(), extra.end());
  ++starts_;
  pid_ = fork();
  if (pid_ == 0) {
    for (const auto& [k, v] : env_) setenv(k.c_str(), v.c_str(), 1);
    if (fd_limit_ > 0) {
      rlimit rl{static_cast<rlim_t>(fd_limit_), static_cast<rlim_t>(fd_limit_)};
      setrlimit(RLIMIT_NOFILE, &rl);
    }
    int fd = open(log_path().c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd >= 0) {
      dup2(fd, 1);
      dup2(fd, 2);
    }
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  bool up = eventually(
      [&] {
        int status = 0;
        if (waitpid(pid_, &status, WNOHANG) == pid_) {
          pid_ = -1;
          return true;  // died
        }
        return fs::exists(port_file);
      },
      std::chrono::seconds(60));
  if (!up || pid_ < 0) return false;
  std::ifstream in(port_file);
  int p = 0;
  in >> p;
  port_ = static_cast<unsigned short>(p);
  return eventually(
      [&] {
        try {
          http_client c(port_);
          return c.get(wait_ready ? "/readyz" : "/healthz", "").status == 200;
        } catch (...) {
          return false;
        }
      },
      std::chrono::seconds(30));
}

void server_process::kill_hard() {
  if (pid_ <= 0) return;
  ::kill(pid_, SIGKILL);
  int status = 0;
  waitpid(pid_, &status, 0);
  pid_ = -1;
}

int server_process::terminate(std::chrono::seconds deadline) {
  if (pid_ <= 0) return -1;
  ::kill(pid_, SIGTERM);
  int status = 0;
  int code = -1;
  bool exited = eventually(
      [&] {
        if (waitpid(pid_, &status, WNOHANG) == pid_) {
          code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
          return true;
        }
        return false;
      },
      deadline);
  if (!exited) {
    kill_hard();
    return -1;
  }
  pid_ = -1;
  // A sanitizer report in the server is a failure even when it exits 0.
  const std::string text = log();
  if (text.find("WARNING: ThreadSanitizer") != std::string::npos || text.find("ERROR: AddressSanitizer") != std::string::npos ||
      text.find("runtime error:") != std::string::npos)
    return 99;
  return code;
}

double server_process::cpu_seconds() const {
  std::ifstream in("/proc/" + std::to_string(pid_) + "/stat");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto close = text.rfind(')');
  if (close == std::string::npos) return -1;
  std::istringstream rest(text.substr(close + 2));
  std::string field;
  double utime = 0, stime = 0;
  // Fields after the command: state(3) ... utime(14) stime(15).
  for (int i = 3; i <= 15 && rest >> field; ++i) {
    if (i == 14) utime = std::stod(field);
    if (i == 15) stime = std::stod(field);
  }
  return (utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

std::string raw_exchange(unsigned short port, const std::string& bytes, std::chrono::milliseconds timeout) {
  net::io_context ioc;
  tcp::socket sock(ioc);
  boost::system::error_code ec;
  sock.connect({net::ip::make_address("127.0.0.1"), port}, ec);
  if (ec) return {};
  // Write what the server lets us write; a server may answer and stop reading early.
  net::write(sock, net::buffer(bytes), ec);
  std::string out;
  const auto end = std::chrono::steady_clock::now() + timeout;
  sock.non_blocking(true, ec);
  char buf[16384];
  while (std::chrono::steady_clock::now() < end) {
    const auto n = sock.read_some(net::buffer(buf), ec);
    if (ec == net::error::would_block) {
      struct timespec ts{0, 2'000'000};
      nanosleep(&ts, nullptr);
      continue;
    }
    if (ec) break;
    out.append(buf, n);
  }
  return out;
}

int raw_status(const std::string& raw) {
  if (raw.rfind("HTTP/1.1 ", 0) != 0 || raw.size() < 12) return 0;
  return std::atoi(raw.substr(9, 3).c_str());
}

std::string raw_body(const std::string& raw) {
  const auto p = raw.find("\r\n\r\n");
  return p == std::string::npos ? std::string() : raw.substr(p + 4);
}

std::string server_process::log() const {
  std::ifstream in(log_path());
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// ---- http ----

json http_result::json_body() const { return json::parse(body, nullptr, false); }

std::string http_result::header(const std::string& name) const {
  auto it = headers.find(lower(name));
  return it == headers.end() ? std::string() : it->second;
}

struct http_client::impl {
  net::io_context ioc;
  std::unique_ptr<beast::tcp_stream> stream_ptr;
  beast::flat_buffer buffer;
  unsigned short port;
  bool open = false;
  beast::tcp_stream& stream() { return *stream_ptr; }

  void connect() {
    stream_ptr = std::make_unique<beast::tcp_stream>(ioc);
    buffer.clear();
    tcp::endpoint ep(net::ip::make_address("127.0.0.1"), port);
    stream().expires_after(std::chrono::seconds(10));
    bool done = false;
    beast::error_code result;
    stream().async_connect(ep, [&](beast::error_code ec) {
      result = ec;
      done = true;
    });
    run_until(ioc, done);
    if (result) throw beast::system_error(result);
    open = true;
  }
};

http_client::http_client(unsigned short port) : impl_(std::make_unique<impl>()) {
  impl_->port = port;
  impl_->connect();
}

http_client::~http_client() {
  beast::error_code ec;
  if (impl_->stream_ptr) impl_->stream().socket().shutdown(tcp::socket::shutdown_both, ec);
}

http_result http_client::request(const std::string& method, const std::string& target, const std::string& body,
                                 const std::string& token, const std::map<std::string, std::string>& headers) {
  for (int attempt = 0; attempt < 2; ++attempt) {
    if (!impl_->open) impl_->connect();
    http::request<http::string_body> req;
    req.version(11);
    req.target(target);
    if (http::string_to_verb(method) == http::verb::unknown) req.method_string(method);  // made-up verbs too
    else req.method(http::string_to_verb(method));
    req.set(http::field::host, "127.0.0.1");
    if (!token.empty()) req.set(http::field::authorization, "Bearer " + token);
    for (const auto& [k, v] : headers) req.set(k, v);
    if (!body.empty() || method == "POST" || method == "PUT") {
      req.set(http::field::content_type, "application/json");
      req.body() = body;
    }
    req.keep_alive(true);
    req.prepare_payload();
    impl_->stream().expires_after(std::chrono::seconds(30));
    bool done = false;
    beast::error_code wec;
    http::async_write(impl_->stream(), req, [&](beast::error_code ec, std::size_t) {
      wec = ec;
      done = true;
    });
    run_until(impl_->ioc, done);
    http::response<http::string_body> res;
    http::response_parser<http::string_body> parser;
    parser.body_limit(64 * 1024 * 1024);
    if (method == "HEAD") parser.skip(true);  // a HEAD answer has headers only
    done = false;
    beast::error_code rec;
    http::async_read(impl_->stream(), impl_->buffer, parser, [&](beast::error_code ec, std::size_t) {
      rec = ec;
      done = true;
    });
    run_until(impl_->ioc, done);
    if (rec) {
      // The server may close a kept-alive connection (e.g. after 413); retry once on a new one.
      impl_->open = false;
      if (attempt == 0 && (wec || rec == http::error::end_of_stream || rec == net::error::connection_reset)) continue;
      throw beast::system_error(rec);
    }
    res = parser.release();
    http_result out;
    out.status = static_cast<int>(res.result_int());
    for (const auto& f : res) out.headers[lower(std::string(f.name_string()))] = std::string(f.value());
    out.body = res.body();
    if (!res.keep_alive()) impl_->open = false;
    return out;
  }
  throw std::runtime_error("unreachable");
}

// ---- websocket ----

struct ws_client::impl {
  net::io_context ioc;
  websocket::stream<beast::tcp_stream> ws{ioc};
  beast::flat_buffer buffer;
  bool connected = false;
  int handshake_status = 0;
  int close_code = 0;
  std::string close_reason;
  std::string last_error;
};

ws_client::ws_client(unsigned short port, const std::string& target, const std::string& token, bool query_token,
                     int receive_buffer)
    : impl_(std::make_unique<impl>()) {
  auto& s = beast::get_lowest_layer(impl_->ws);
  if (receive_buffer > 0) {
    s.socket().open(tcp::v4());
    s.socket().set_option(net::socket_base::receive_buffer_size(receive_buffer));
  }
  s.expires_after(std::chrono::seconds(10));
  bool done = false;
  beast::error_code result;
  s.async_connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port), [&](beast::error_code ec) {
    result = ec;
    done = true;
  });
  run_until(impl_->ioc, done);
  if (result) return;
  std::string t = target;
  if (query_token && !token.empty()) t += (t.find('?') == std::string::npos ? "?" : "&") + std::string("access_token=") + token;
  if (!query_token && !token.empty())
    impl_->ws.set_option(websocket::stream_base::decorator([token](websocket::request_type& req) {
      req.set(http::field::sec_websocket_protocol, "d4gr.v1, bearer." + token);
    }));
  impl_->ws.read_message_max(64 * 1024 * 1024);
  websocket::response_type res;
  done = false;
  impl_->ws.async_handshake(res, "127.0.0.1", t, [&](beast::error_code ec) {
    result = ec;
    done = true;
  });
  run_until(impl_->ioc, done);
  impl_->handshake_status = static_cast<int>(res.result_int());
  impl_->connected = !result;
}

ws_client::~ws_client() {
  beast::error_code ec;
  beast::get_lowest_layer(impl_->ws).socket().close(ec);
}

bool ws_client::connected() const { return impl_->connected; }
int ws_client::handshake_status() const { return impl_->handshake_status; }
int ws_client::close_code() const { return impl_->close_code; }
std::string ws_client::close_reason() const { return impl_->close_reason; }
std::string ws_client::last_error() const { return impl_->last_error; }

void ws_client::send(const json& frame) { send_text(frame.dump()); }

void ws_client::send_text(const std::string& text) {
  if (!impl_->connected) return;
  beast::get_lowest_layer(impl_->ws).expires_after(std::chrono::seconds(10));
  impl_->ws.text(true);
  impl_->ws.auto_fragment(false);  // one frame: a size limit is hit at its header
  bool done = false;
  beast::error_code result;
  impl_->ws.async_write(net::buffer(text), [&](beast::error_code ec, std::size_t) {
    result = ec;
    done = true;
  });
  run_until(impl_->ioc, done);
  // A failed write is reported by the next read (which may still find a close frame).
}

std::optional<json> ws_client::read(std::chrono::milliseconds timeout) {
  if (!impl_->connected) return std::nullopt;
  beast::get_lowest_layer(impl_->ws).expires_after(timeout);
  bool done = false;
  beast::error_code result;
  impl_->ws.async_read(impl_->buffer, [&](beast::error_code ec, std::size_t) {
    result = ec;
    done = true;
  });
  run_until(impl_->ioc, done);
  if (result) {
    impl_->connected = false;
    impl_->last_error = result.message();
    if (result == websocket::error::closed) {
      impl_->close_code = impl_->ws.reason().code;
      impl_->close_reason = std::string(impl_->ws.reason().reason.data(), impl_->ws.reason().reason.size());
    }
    return std::nullopt;
  }
  std::string text = beast::buffers_to_string(impl_->buffer.data());
  impl_->buffer.consume(impl_->buffer.size());
  return json::parse(text, nullptr, false);
}

void ws_client::close() {
  if (!impl_->connected) return;
  beast::get_lowest_layer(impl_->ws).expires_after(std::chrono::seconds(5));
  bool done = false;
  impl_->ws.async_close(websocket::close_code::normal, [&](beast::error_code) { done = true; });
  run_until(impl_->ioc, done);
  impl_->connected = false;
}

void ws_client::drop() {
  beast::error_code ec;
  beast::get_lowest_layer(impl_->ws).socket().close(ec);
  impl_->connected = false;
}

}  // namespace d4gr::test
