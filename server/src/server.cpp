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

}  // namespace

int run_server(const Config& config, logger& log) {
  Config cfg = config;
  // Descriptors: as many as allowed, and a connection bound that acts before
  // accept() fails: a reserve for the store's connections, the log, the
  // refusals over the bound and the threads' own needs.
  const rlim_t fd_limit = raise_descriptor_limit(log);
  const std::size_t reserve = 64 + 64 /* refusal margin */ + static_cast<std::size_t>(cfg.threads + cfg.workers) * 2;
  const std::size_t auto_bound = fd_limit > reserve + 16 ? static_cast<std::size_t>(fd_limit) - reserve : 16;
  if (cfg.limits.max_connections == 0) cfg.limits.max_connections = auto_bound;
  else if (cfg.limits.max_connections > auto_bound)
    log.warn("--max-connections is above what the descriptor limit allows; accept may fail first",
             {{"max_connections", cfg.limits.max_connections}, {"descriptor_limit", fd_limit}});
  std::filesystem::path web_root;
  if (!cfg.web.empty()) {
    std::error_code wec;
    web_root = std::filesystem::canonical(cfg.web, wec);
    if (wec || !std::filesystem::is_directory(web_root, wec)) {
      log.error("the --web directory does not exist", {{"web", cfg.web}});
      return 1;
    }
  }

  // The store.
  storage::StoreOptions so;
  so.queue_capacity = cfg.store_queue;
  so.max_batch = cfg.store_batch;
  so.max_page = cfg.limits.max_page;
  so.reader_connections = static_cast<std::size_t>(std::max(2, cfg.threads + 1));
  std::error_code fec;
  const bool postgres = storage::is_postgres_url(cfg.db);
  const std::string db_name = postgres ? storage::redact_postgres_url(cfg.db) : cfg.db;  // never a password in a log
  if (!postgres)
    if (auto dir = std::filesystem::path(cfg.db).parent_path(); !dir.empty()) std::filesystem::create_directories(dir, fec);
  std::optional<storage::Store> store_holder;
  try {
    store_holder.emplace(storage::Store::open(cfg.db, so));
  } catch (const std::exception& ex) {
    log.error("cannot open the database", {{"db", db_name}, {"error", ex.what()}});
    return 1;
  }
  storage::Store& store = *store_holder;
  const auto info = store.info();
  log.info("database open", {{"db", info.path}, {"backend", info.backend}, {"schema_version", info.schema_version},
                             {"journal_mode", info.journal_mode}, {"synchronous", info.synchronous}});
  if (const auto h = store.health(); !h.writable)
    log.error("the database cannot be written: serving reads only, /readyz answers 503 until it can",
              {{"db", info.path}, {"reason", h.reason}});

  // The domains.
  domain_registry domains(cfg.domains);
  if (auto errors = domains.load_all(); !errors.empty()) {
    for (const auto& e : errors) log.error("domain does not load", {{"error", e}});
    return 1;
  }
  {
    nlohmann::json names = nlohmann::json::array();
    for (const auto& d : domains.all()) names.push_back(d->name);
    log.info("domains loaded", {{"dir", cfg.domains}, {"domains", names}});
  }

  // First start: an admin token, printed once on stdout (never logged).
  if (store.list_tokens().empty()) {
    storage::Status err;
    if (auto t = create_token(store, storage::TokenScope::admin, {}, "bootstrap", err)) {
      std::printf("admin token (shown once): %s\n", t->secret.c_str());
      std::fflush(stdout);
      log.info("bootstrap admin token created", {{"token_id", t->id}});
    } else {
      log.warn("could not create the bootstrap admin token", {{"error", err.to_string()}});
    }
  }

  metrics stats;
  authenticator auth(store, cfg.token_cache_ms);
  net::thread_pool workers(static_cast<std::size_t>(cfg.workers));
  // Store calls of requests (lookups, lists, history, takeovers): a few threads, so a
  // slow database holds up requests that need it and nothing else.
  net::thread_pool blocking(static_cast<std::size_t>(std::max(4, cfg.threads * 2)));
  session_context sctx(workers, store, stats, log, cfg.limits);
  replica self(store, log, cfg.replica_id, std::chrono::milliseconds(cfg.lease_ms));
  sctx.replica_id = cfg.replica_id;
  sctx.may_write = [&self] { return self.may_write(); };
  {
    net::io_context ioc(cfg.threads);
    session_manager sessions(ioc, sctx, domains);

    // Listen first (the advertised address needs the port), serve after the restore.
    api_services svc{cfg, domains, auth, sessions, store, stats, log, workers, blocking, sctx, web_root};
    rest_api api(svc);
    auto state = std::make_shared<shared_state>(api, cfg, stats, log);
    auto lst = std::make_shared<listener>(ioc, state);
    if (auto err = lst->open(cfg.bind, static_cast<unsigned short>(cfg.port)); !err.empty()) {
      log.error("cannot listen", {{"error", err}});
      blocking.join();
      workers.join();
      return 1;
    }
    const std::string address = !cfg.advertise_url.empty()
                                    ? cfg.advertise_url
                                    : "http://" + (cfg.bind == "0.0.0.0" || cfg.bind == "::" ? std::string("127.0.0.1") : cfg.bind) +
                                          ":" + std::to_string(lst->port());
    if (auto err = self.start(address, [&sessions](bool superseded) { sessions.reconcile(superseded); })) {
      log.error("cannot join the replicas", {{"error", *err}});
      blocking.join();
      workers.join();
      return 1;
    }

    // Restore the sessions this replica owns before serving.
    const auto t0 = std::chrono::steady_clock::now();
    const auto restored = sessions.restore_all(cfg.workers);
    log.info("sessions restored", {{"sessions", restored}, {"replica_id", cfg.replica_id},
                                   {"ms", std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count()}});
    svc.ready = true;
    if (!cfg.port_file.empty() && !write_port_file(cfg.port_file, lst->port()))
      log.warn("cannot write the port file", {{"path", cfg.port_file}});
    log.info("listening", {{"bind", cfg.bind},
                           {"port", lst->port()},
                           {"url", "http://" + cfg.bind + ":" + std::to_string(lst->port())},
                           {"threads", cfg.threads},
                           {"workers", cfg.workers},
                           {"max_connections", cfg.limits.max_connections},
                           {"descriptor_limit", fd_limit}});
    lst->run();

    // Graceful shutdown on the first signal; at once on the second.
    net::signal_set signals(ioc, SIGINT, SIGTERM);
    bool shutting_down = false;
    std::function<void(error_code, int)> on_signal = [&](error_code ec, int sig) {
      if (ec) return;
      if (shutting_down) {
        log.warn("second signal: stopping now", {{"signal", sig}});
        ioc.stop();
        return;
      }
      shutting_down = true;
      signals.async_wait(on_signal);
      log.info("shutting down", {{"signal", sig}, {"in_flight", sctx.in_flight.load()}});
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(cfg.shutdown_timeout_s);
      sctx.accepting = false;
      state->stopping = true;
      lst->stop();
      // Finish the steps in flight, then close the sockets. The last part of
      // the deadline is kept for the close handshakes, so every client gets its
      // 1001 even when steps were still queued.
      const auto close_grace = std::min<std::chrono::steady_clock::duration>(
          std::chrono::seconds(2), std::chrono::milliseconds(cfg.shutdown_timeout_s * 1000 / 2));
      wait_until(ioc, [&] { return sctx.in_flight.load() == 0; }, deadline - close_grace, [&, deadline](bool finished) {
        if (!finished) log.warn("shutdown: steps still in flight at the deadline", {{"in_flight", sctx.in_flight.load()}});
        for (auto& ws : state->websockets()) ws->finish(1001, "server shutting down", /*urgent=*/true);
        wait_until(ioc, [&] { return state->websocket_count() == 0 && state->active_requests.load() == 0; }, deadline,
                   [&](bool closed) {
                     if (!closed) log.warn("shutdown: connections still open at the deadline",
                                           {{"websockets", state->websocket_count()}});
                     ioc.stop();
                   });
      });
    };
    signals.async_wait(on_signal);

    std::vector<std::thread> io_threads;
    for (int i = 1; i < cfg.threads; ++i) io_threads.emplace_back([&ioc] { ioc.run(); });
    ioc.run();
    for (auto& t : io_threads) t.join();
    blocking.join();
    workers.join();
    for (auto& live : sessions.all()) live->forget_watchers_after_stop();
  }
  // Everything accepted is committed: our sessions are free for the other replicas now
  // (not after a forced stop with steps in flight: those wait for the lease to run out).
  self.stop(/*retire=*/sctx.in_flight.load() == 0);
  // Fold the WAL into the main file.
  store.stop();
  if (auto st = store.checkpoint(); !st.ok()) log.warn("checkpoint incomplete", {{"status", st.to_string()}});
  log.info("stopped", nlohmann::json::object());
  return 0;
}

}  // namespace d4gr::server
