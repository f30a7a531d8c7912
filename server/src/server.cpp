#include "server.hpp"

#include <sys/resource.h>

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <thread>

#include "auth.hpp"
#include "d4gr/storage/postgres.hpp"
#include "domain_registry.hpp"
#include "lifecycle.hpp"
#include "listener.hpp"
#include "metrics.hpp"
#include "replica.hpp"
#include "rest_api.hpp"
#include "session_manager.hpp"
#include "shared_state.hpp"

namespace d4gr::server {

namespace {

bool write_port_file(const std::string& path, unsigned short port) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    out << port << "\n";
    if (!out) return false;
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  return !ec;
}

// Polls `done` every 10 ms on the io_context until it holds or `deadline` passes, then calls `next`.
void wait_until(net::io_context& ioc, std::function<bool()> done, std::chrono::steady_clock::time_point deadline,
                std::function<void(bool)> next) {
  if (done()) return next(true);
  if (std::chrono::steady_clock::now() >= deadline) return next(false);
  auto t = std::make_shared<net::steady_timer>(ioc, std::chrono::milliseconds(10));
  t->async_wait([&ioc, t, done = std::move(done), deadline, next = std::move(next)](error_code) mutable {
    wait_until(ioc, std::move(done), deadline, std::move(next));
  });
}

// Raises the soft descriptor limit to the hard one; the soft limit now.
rlim_t raise_descriptor_limit(logger& log) {
  rlimit rl{};
  if (getrlimit(RLIMIT_NOFILE, &rl) != 0) return 1024;
  const rlim_t want = rl.rlim_max == RLIM_INFINITY ? std::max<rlim_t>(rl.rlim_cur, 1u << 20) : rl.rlim_max;
  if (want > rl.rlim_cur) {
    rlimit raised = rl;
    raised.rlim_cur = want;
    if (setrlimit(RLIMIT_NOFILE, &raised) == 0) rl = raised;
    else log.warn("cannot raise the descriptor limit", {{"soft", rl.rlim_cur}, {"hard", rl.rlim_max}});
  }
  return rl.rlim_cur;
}

// The composition root: every service, built in dependency order and driven through
// the phases of lifecycle.hpp. Members are declared in the order they are built, so they
// are destroyed in reverse: nothing outlives what it uses.
//
//   service        start                         drain                         stop
//   store          open, migrate                 -                             drain the writer, checkpoint
//   domains        load every file               -                             -
//   replica        register, heartbeat           -                             release our sessions
//   sessions       restore what we own           refuse new inputs, finish      drop watchers
//                                                the accepted ones
//   listener       bind, accept                  stop accepting                -
//   connections    -                             WebSockets 1001, HTTP finishes -
//   pools          threads                       -                             join
class server_root {
 public:
  server_root(const Config& config, logger& log) : cfg_(config), log_(log), life_(log) {}
  ~server_root() {
    if (replica_) replica_->stop(/*retire=*/false);  // its heartbeat calls into the sessions
  }

  int run() {
    if (!start()) return 1;
    life_.enter(phase::restoring);
    restore();
    life_.enter(phase::serving);
    serve();  // until the signals and the drain stop the I/O threads
    stop();
    life_.enter(phase::stopped);
    log_.info("stopped", nlohmann::json::object());
    return 0;
  }

 private:
  // ---- starting ----
  bool start() {
    const rlim_t fd_limit = raise_descriptor_limit(log_);
    // A reserve for the store's connections, the log, the refusals over the bound and
    // the threads' own needs: the bound acts before accept() fails.
    const std::size_t reserve = 64 + 64 + static_cast<std::size_t>(cfg_.threads + cfg_.workers) * 2;
    const std::size_t auto_bound = fd_limit > reserve + 16 ? static_cast<std::size_t>(fd_limit) - reserve : 16;
    if (cfg_.limits.max_connections == 0) cfg_.limits.max_connections = auto_bound;
    else if (cfg_.limits.max_connections > auto_bound)
      log_.warn("--max-connections is above what the descriptor limit allows; accept may fail first",
                {{"max_connections", cfg_.limits.max_connections}, {"descriptor_limit", fd_limit}});
    fd_limit_ = fd_limit;
    if (!cfg_.web.empty()) {
      std::error_code wec;
      web_root_ = std::filesystem::canonical(cfg_.web, wec);
      if (wec || !std::filesystem::is_directory(web_root_, wec)) {
        log_.error("the --web directory does not exist", {{"web", cfg_.web}});
        return false;
      }
    }
    if (!open_store() || !load_domains()) return false;
    bootstrap_token();

    stats_.emplace();
    auth_.emplace(*store_, cfg_.token_cache_ms);
    workers_.emplace(static_cast<std::size_t>(cfg_.workers));
    // Store calls of requests (lookups, lists, history, takeovers): a few threads of their
    // own, so a slow database holds up the requests that need it and nothing else.
    blocking_.emplace(static_cast<std::size_t>(std::max(4, cfg_.threads * 2)));
    sctx_.emplace(*workers_, *blocking_, *store_, *stats_, log_, cfg_.limits);
    replica_.emplace(*store_, log_, cfg_.replica_id, std::chrono::milliseconds(cfg_.lease_ms));
    sctx_->replica_id = cfg_.replica_id;
    sctx_->may_write = [r = &*replica_] { return r->may_write(); };
    ioc_.emplace(cfg_.threads);
    sessions_.emplace(*ioc_, *sctx_, *domains_);
    svc_.emplace(api_services{cfg_, *domains_, *auth_, *sessions_, *store_, *stats_, log_, *workers_, *blocking_,
                              *sctx_, web_root_, life_});
    api_.emplace(*svc_);
    state_ = std::make_shared<shared_state>(*api_, cfg_, *stats_, log_);
    stats_->current_phase = [this] { return life_.now(); };
    stats_->lease_fresh = [this] { return replica_->may_write(); };

    // Listen before the restore (the advertised address needs the port); requests wait in
    // the backlog or get 503 not_ready until serving.
    listener_ = std::make_shared<listener>(*ioc_, state_);
    if (auto err = listener_->open(cfg_.bind, static_cast<unsigned short>(cfg_.port)); !err.empty()) {
      log_.error("cannot listen", {{"error", err}});
      return false;
    }
    if (!cfg_.port_file.empty() && !write_port_file(cfg_.port_file, listener_->port()))
      log_.warn("cannot write the port file", {{"path", cfg_.port_file}});
    const std::string host = cfg_.bind == "0.0.0.0" || cfg_.bind == "::" ? std::string("127.0.0.1") : cfg_.bind;
    const std::string address =
        !cfg_.advertise_url.empty() ? cfg_.advertise_url : "http://" + host + ":" + std::to_string(listener_->port());
    if (cfg_.advertise_url.empty() && host != cfg_.bind && storage::is_postgres_url(cfg_.db))
      log_.warn("bound to every address without --advertise-url: other replicas are sent to 127.0.0.1",
                {{"advertise_url", address}});
    if (auto err = replica_->start(address, [s = &*sessions_](bool superseded) { s->reconcile(superseded); })) {
      log_.error("cannot join the replicas", {{"error", *err}});
      return false;
    }
    return true;
  }

  bool open_store() {
    storage::StoreOptions so;
    so.queue_capacity = cfg_.store_queue;
    so.max_batch = cfg_.store_batch;
    so.max_page = cfg_.limits.max_page;
    so.reader_connections = static_cast<std::size_t>(std::max(2, cfg_.threads + 1));
    const bool postgres = storage::is_postgres_url(cfg_.db);
    const std::string db_name = postgres ? storage::redact_postgres_url(cfg_.db) : cfg_.db;  // never a password in a log
    std::error_code fec;
    if (!postgres)
      if (auto dir = std::filesystem::path(cfg_.db).parent_path(); !dir.empty()) std::filesystem::create_directories(dir, fec);
    try {
      store_.emplace(storage::Store::open(cfg_.db, so));
    } catch (const std::exception& ex) {
      log_.error("cannot open the database", {{"db", db_name}, {"error", ex.what()}});
      return false;
    }
    const auto info = store_->info();
    log_.info("database open", {{"db", info.path}, {"backend", info.backend}, {"schema_version", info.schema_version},
                                {"journal_mode", info.journal_mode}, {"synchronous", info.synchronous}});
    if (const auto h = store_->health(); !h.writable)
      log_.error("the database cannot be written: serving reads only, /readyz answers 503 until it can",
                 {{"db", info.path}, {"reason", h.reason}});
    return true;
  }

  bool load_domains() {
    domains_.emplace(cfg_.domains);
    if (auto errors = domains_->load_all(); !errors.empty()) {
      for (const auto& e : errors) log_.error("domain does not load", {{"error", e}});
      return false;
    }
    nlohmann::json names = nlohmann::json::array();
    for (const auto& d : domains_->all()) names.push_back(d->name);
    log_.info("domains loaded", {{"dir", cfg_.domains}, {"domains", names}});
    return true;
  }

  // First start of an empty database: an admin token, printed once on stdout (never logged).
  void bootstrap_token() {
    if (!store_->list_tokens().empty()) return;
    storage::Status err;
    if (auto t = create_token(*store_, storage::TokenScope::admin, {}, "bootstrap", err)) {
      std::printf("admin token (shown once): %s\n", t->secret.c_str());
      std::fflush(stdout);
      log_.info("bootstrap admin token created", {{"token_id", t->id}});
    } else {
      log_.warn("could not create the bootstrap admin token", {{"error", err.to_string()}});
    }
  }

  // ---- restoring ----
  void restore() {
    const auto t0 = std::chrono::steady_clock::now();
    const auto restored = sessions_->restore_all(cfg_.workers);
    log_.info("sessions restored", {{"sessions", restored}, {"replica_id", cfg_.replica_id},
                                    {"ms", std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count()}});
  }

  // ---- serving, then draining ----
  void serve() {
    log_.info("listening", {{"bind", cfg_.bind},
                            {"port", listener_->port()},
                            {"url", "http://" + cfg_.bind + ":" + std::to_string(listener_->port())},
                            {"advertise_url", replica_->address()},
                            {"replica_id", cfg_.replica_id},
                            {"threads", cfg_.threads},
                            {"workers", cfg_.workers},
                            {"max_connections", cfg_.limits.max_connections},
                            {"descriptor_limit", fd_limit_}});
    listener_->run();
    net::signal_set signals(*ioc_, SIGINT, SIGTERM);
    std::function<void(error_code, int)> on_signal = [&](error_code ec, int sig) {
      if (ec) return;
      if (life_.now() == phase::draining) {
        log_.warn("second signal: stopping now", {{"signal", sig}});
        ioc_->stop();
        return;
      }
      signals.async_wait(on_signal);
      log_.info("shutting down", {{"signal", sig}, {"in_flight", sctx_->in_flight.load()}});
      drain(std::chrono::steady_clock::now() + std::chrono::seconds(cfg_.shutdown_timeout_s));
    };
    signals.async_wait(on_signal);
    std::vector<std::thread> io_threads;
    for (int i = 1; i < cfg_.threads; ++i) io_threads.emplace_back([this] { ioc_->run(); });
    ioc_->run();
    for (auto& t : io_threads) t.join();
  }

  // Stop taking work, finish the steps in flight, then close the sockets. The last part
  // of the deadline is kept for the close handshakes, so every client gets its 1001 even
  // when steps were still queued. A second signal or the deadline cuts it short.
  void drain(std::chrono::steady_clock::time_point deadline) {
    life_.enter(phase::draining);
    sctx_->accepting = false;
    state_->stopping = true;
    listener_->stop();
    const auto close_grace = std::min<std::chrono::steady_clock::duration>(
        std::chrono::seconds(2), std::chrono::milliseconds(cfg_.shutdown_timeout_s * 1000 / 2));
    wait_until(*ioc_, [this] { return sctx_->in_flight.load() == 0; }, deadline - close_grace, [this, deadline](bool finished) {
      if (!finished) log_.warn("shutdown: steps still in flight at the deadline", {{"in_flight", sctx_->in_flight.load()}});
      for (auto& ws : state_->websockets()) ws->finish(1001, "server shutting down", /*urgent=*/true);
      wait_until(*ioc_, [this] { return state_->websocket_count() == 0 && state_->active_requests.load() == 0; }, deadline,
                 [this](bool closed) {
                   if (!closed)
                     log_.warn("shutdown: connections still open at the deadline", {{"websockets", state_->websocket_count()}});
                   ioc_->stop();
                 });
    });
  }

  // ---- stopping: the reverse of starting ----
  void stop() {
    // What is left only flushes what was acknowledged: a further signal must not kill the
    // process half-way through it. (The signal set is gone with serve(), and Asio put the
    // default action back when it went.)
    std::signal(SIGINT, SIG_IGN);
    std::signal(SIGTERM, SIG_IGN);
    blocking_->join();
    workers_->join();
    for (auto& live : sessions_->all()) live->forget_watchers_after_stop();
    // Everything accepted is committed: our sessions are free for the other replicas now
    // (not after a forced stop with steps in flight: those wait for the lease to run out).
    replica_->stop(/*retire=*/sctx_->in_flight.load() == 0);
    store_->stop();
    if (auto st = store_->checkpoint(); !st.ok()) log_.warn("checkpoint incomplete", {{"status", st.to_string()}});
  }

  Config cfg_;
  logger& log_;
  lifecycle life_;
  std::filesystem::path web_root_;
  rlim_t fd_limit_ = 0;
  std::optional<storage::Store> store_;
  std::optional<domain_registry> domains_;
  std::optional<metrics> stats_;
  std::optional<authenticator> auth_;
  std::optional<net::thread_pool> workers_;
  std::optional<net::thread_pool> blocking_;
  std::optional<session_context> sctx_;
  std::optional<replica> replica_;
  std::optional<net::io_context> ioc_;
  std::optional<session_manager> sessions_;
  std::optional<api_services> svc_;
  std::optional<rest_api> api_;
  std::shared_ptr<shared_state> state_;
  std::shared_ptr<listener> listener_;
};

}  // namespace

int run_server(const Config& config, logger& log) { return server_root(config, log).run(); }

}  // namespace d4gr::server
