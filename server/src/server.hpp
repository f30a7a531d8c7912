// The server as a set of services composed in one place (BeastLounge's
// habit): store, domains, sessions, router, listener, signals. run() starts
// them in order, blocks until SIGTERM/SIGINT, and shuts down gracefully:
//   1. stop accepting connections and inputs (new inputs get 503);
//   2. wait for every accepted input to be answered (its step finished and durable);
//   3. close every WebSocket with 1001, let HTTP connections finish their response;
//   4. stop the I/O threads and the worker pool, drain the store, checkpoint the WAL.
// A second signal, or --shutdown-timeout seconds, cuts steps 2-3 short.
#pragma once

#include "config.hpp"
#include "logger.hpp"

namespace d4gr::server {

// Returns the process exit code.
int run_server(const Config& config, logger& log);

}  // namespace d4gr::server
