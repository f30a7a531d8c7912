// The HTTP API of product.md, as plain functions of a request: routing,
// authentication, scopes, validation, and the calls into sessions, store and
// domains. No Beast here: http_session turns Beast messages into these plain
// values and back, so this file compiles quickly and reads like the spec.
//
// Every refusal is an api::Problem turned into application/problem+json at
// one place (problem_response). Every check runs before anything is queued or
// written, so a refused request changes nothing.
#pragma once

#include <atomic>
#include <chrono>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "auth.hpp"
#include "config.hpp"
#include "d4gr/api/problem.hpp"
#include "domain_registry.hpp"
#include "lifecycle.hpp"
#include "logger.hpp"
#include "metrics.hpp"
#include "net.hpp"
#include "session_manager.hpp"

namespace d4gr::server {

// A request as the router sees it: the target already split and decoded by
// parse_target (request_target.hpp), so every string here is valid UTF-8.
struct http_request {
  std::string method;  // "GET" (HEAD is answered as GET without a body)
  std::string path;    // the raw path as sent, no query (printable ASCII)
  std::string target;  // the raw target as sent, path and query (a redirect repeats it)
  std::vector<std::string> segments;  // decoded segments (routing never sees a decoded '/')
  std::map<std::string, std::string> query;  // never logged: it may hold access_token
  std::string body;
  std::string authorization;
  std::string websocket_protocols;  // Sec-WebSocket-Protocol
  std::string origin;               // Origin (CORS)
  std::string cors_method;          // Access-Control-Request-Method (preflight)
  std::string if_none_match;
  std::string request_id;
  std::string remote;
  std::chrono::steady_clock::time_point received = std::chrono::steady_clock::now();
};

struct http_response {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::string file;  // when set, the body is this file, streamed (static assets)
  std::string cache_control = "no-store";
  std::vector<std::pair<std::string, std::string>> headers;
};

using respond_fn = std::function<void(http_response)>;

// What a WebSocket upgrade needs once it is allowed.
struct ws_plan {
  std::shared_ptr<live_session> session;
  bool read_only = true;
  std::optional<std::int64_t> after;
  std::string subprotocol;  // echoed in the handshake response ("" = none)
  std::string token_id;
  std::string token_secret;  // re-checked while the connection lives (revocation); never logged
  std::string request_id;
};

// Fixed at start; shared by every connection.
struct api_services {
  const Config& config;
  domain_registry& domains;
  authenticator& auth;
  session_manager& sessions;
  storage::Store& store;
  metrics& stats;
  logger& log;
  net::thread_pool& workers;
  // Where requests that touch the store run: never an I/O thread (a slow or restarting
  // database must not stall other connections), never the engine's workers.
  net::thread_pool& blocking;
  session_context& session_ctx;
  std::filesystem::path web_root;  // canonical --web directory; empty = no static files
  lifecycle& life;                 // the phase (lifecycle.hpp): not ready until restored
};

class rest_api {
 public:
  explicit rest_api(api_services& s) : s_(s) {}

  // Answers `req` through `respond` (once; possibly from another thread).
  void handle(http_request req, respond_fn respond);

  // Checks a WebSocket upgrade request on the blocking pool, then calls `accept` with
  // the plan, or answers the HTTP refusal (or the 307 to the owner) through `respond`.
  // Exactly one of them runs, once, on a pool thread.
  void prepare_websocket(http_request req, respond_fn respond, std::function<void(ws_plan)> accept);

  // For refusals found outside the router (400, 413, 431 from the parser).
  http_response problem_response(const api::Problem& p, const http_request& req) const;
  // Counts and logs a finished request under its route template.
  void record(const http_request& req, const std::string& route, int status) const;
  // The metric label of a request: its route template ("/v1/sessions/{id}/events"),
  // "static" or "unmatched". Never a client string.
  static std::string route_of(const std::vector<std::string>& segments);
  // The largest body the route of `segments` accepts for `method`.
  std::size_t body_limit(std::string_view method, const std::vector<std::string>& segments) const;
  // CORS headers for a response to a request from `origin` ("" = none).
  void add_cors(const std::string& origin, http_response& r) const;

  api_services& services() { return s_; }

 private:
  struct ctx;
  struct route_def;
  static const std::vector<route_def>& routes();
  static const route_def* match(const std::vector<std::string>& segments, std::vector<std::string>& params);
  void route(std::shared_ptr<ctx> c);
  bool origin_allowed(const std::string& origin) const;
  std::optional<principal> authenticate(ctx& c, bool allow_query_token = false);
  std::optional<storage::SessionRecord> visible_session(ctx& c, const principal& who, const std::string& id);
  // The live session of `rec` on this replica (taking it over if its owner is gone), or
  // nullptr after answering: 307 to the live owner, or the problem. Blocking.
  std::shared_ptr<live_session> served_here(ctx& c, const storage::SessionRecord& rec);
  std::optional<ws_plan> plan_websocket(ctx& c);

  void health(ctx& c);
  void ready(ctx& c);
  void metrics_text(ctx& c);
  void list_domains(ctx& c);
  void get_domain(ctx& c, const std::string& name);
  void put_domain(std::shared_ptr<ctx> c, const std::string& name);
  void create_session(std::shared_ptr<ctx> c);
  void list_sessions(ctx& c);
  void get_session(ctx& c, const std::string& id);
  void end_session(std::shared_ptr<ctx> c, const std::string& id);
  // The loaded session `id` if this token may send to it; otherwise answers
  // the request (404, 403, 409 ended, 500 not loaded) and returns nullptr.
  // `what` names the input in the 409 message ("events", "speech").
  std::shared_ptr<live_session> writable_session(ctx& c, const std::string& id, const char* what);
  void post_event(std::shared_ptr<ctx> c, const std::string& id);
  void post_speech(std::shared_ptr<ctx> c, const std::string& id);
  void get_belief(std::shared_ptr<ctx> c, const std::string& id, bool next_instruction);
  void get_history(ctx& c, const std::string& id);
  void create_token(std::shared_ptr<ctx> c);
  void list_tokens(ctx& c);
  void revoke_token(ctx& c, const std::string& id);
  void static_file(ctx& c);
  void ws_without_upgrade(ctx& c, const std::string& id);

  api_services& s_;
};

}  // namespace d4gr::server
