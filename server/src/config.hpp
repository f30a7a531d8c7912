// The server's configuration: one value, read once in main from command-line
// flags and D4GR_* environment variables (a flag wins over the variable), then
// passed to every service. Every bound the server enforces is here.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace d4gr::server {

struct Limits {
  std::size_t max_body_bytes = 64 * 1024;         // request bodies (413)
  std::size_t max_domain_bytes = 4 * 1024 * 1024; // PUT /v1/domains/{name} bodies (413)
  std::size_t max_header_bytes = 8 * 1024;        // request line + headers (431)
  int max_json_depth = 16;
  std::size_t max_string_length = 4096;           // any JSON string or member name
  std::size_t max_speech_length = 1000;           // speech text
  std::size_t max_sessions_per_user = 16;         // open sessions (409)
  double events_per_second = 20.0;                // sensor + speech, per session (429)
  double events_burst = 20.0;                     // bucket size
  std::size_t session_queue = 64;                 // inputs waiting on one session (429 beyond)
  std::size_t ws_max_message_bytes = 64 * 1024;   // larger frames: close 1009
  std::size_t ws_queue_messages = 1024;           // per connection; beyond: close 1008
  std::size_t ws_queue_bytes = 4 * 1024 * 1024;
  std::size_t ws_send_buffer = 0;                 // SO_SNDBUF of WebSocket sockets; 0 = the OS default
  int ws_idle_timeout_s = 60;                     // no traffic (pings are sent at half of it)
  int http_timeout_s = 30;                        // per request read/write
  std::int64_t max_page = 1000;                   // history and list pages
  // Accepted sockets at once; 0 = the descriptor limit less a reserve (the
  // store, the log, the acceptor's spare), so the limit acts before EMFILE.
  std::size_t max_connections = 0;
};

struct Config {
  std::string bind = "127.0.0.1";
  int port = 8080;
  std::string port_file;          // when set, the bound port is written here once listening
  std::string db = "data/d4gr.db";  // a SQLite path, or postgresql://USER@HOST[:PORT]/DB[?...]
  std::string domains = "domains";
  std::string web;                // static files served at / (optional)
  int threads = 1;                // I/O threads
  int workers = 2;                // engine worker threads
  std::string log_level = "info"; // debug, info, warn, error
  bool access_log = true;
  bool access_log_probes = false; // also log /healthz, /readyz and /metrics (probes are many and say little)
  std::string cors_origin;        // comma-separated origins allowed to call the API from a browser; "*" any; "" none
  int shutdown_timeout_s = 10;
  int token_cache_ms = 5000;      // a revoked token stops working within this
  std::size_t store_queue = 8192;
  std::size_t store_batch = 512;
  // Replicas on one database (docs/deploy.md). Each process needs its own id; a restart
  // with the same id takes its sessions back at once. advertise_url is where the other
  // replicas and the proxy reach this one ("" = http://BIND:PORT once listening).
  std::string replica_id = "local";
  std::string advertise_url;
  int lease_ms = 4000;            // ownership lease; renewed every lease_ms / 4
  Limits limits;
};

// A replica id: 1 to 64 of [A-Za-z0-9_.-] (it names the replica in headers and logs).
bool valid_replica_id(const std::string& id);

// The defaults on this machine: threads = cores / 2, workers = cores.
Config default_config();

// Parses `args` (flags after the sub-command) over the environment. Unknown
// flags and bad values return an error message; `rest` gets positional args.
std::optional<std::string> parse_config(const std::vector<std::string>& args, Config& config,
                                        std::vector<std::string>& rest);

// One line per flag: name, variable, default (as default_config() has it). For --help.
std::string config_help();

}  // namespace d4gr::server
