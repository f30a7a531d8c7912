#include "rest_api.hpp"

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <ctime>

#include "request_target.hpp"
#include "store_status.hpp"

#include "d4gr/api/domain_json.hpp"
#include "d4gr/api/messages.hpp"
#include "d4gr/api/resources.hpp"
#include "d4gr/api/rules.hpp"

namespace d4gr::server {

using nlohmann::json;
using api::errc;
using api::Problem;

namespace {

api::JsonLimits json_limits(const Limits& l) {
  api::JsonLimits j;
  j.max_depth = l.max_json_depth;
  j.max_string = l.max_string_length;
  j.max_speech = l.max_speech_length;
  return j;
}

std::optional<std::int64_t> parse_int(const std::string& s) {
  std::int64_t v = 0;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc{} || p != s.data() + s.size()) return std::nullopt;
  return v;
}

std::string bearer_of(const std::string& authorization) {
  if (authorization.size() > 7 && (authorization.rfind("Bearer ", 0) == 0 || authorization.rfind("bearer ", 0) == 0)) {
    std::string t = authorization.substr(7);
    while (!t.empty() && t.back() == ' ') t.pop_back();
    return t;
  }
  return {};
}

// "bearer.<token>" among the offered subprotocols.
std::string bearer_of_protocols(const std::string& protocols, std::vector<std::string>& offered) {
  std::string found, cur;
  std::istringstream in(protocols);
  while (std::getline(in, cur, ',')) {
    while (!cur.empty() && cur.front() == ' ') cur.erase(cur.begin());
    while (!cur.empty() && cur.back() == ' ') cur.pop_back();
    if (cur.rfind("bearer.", 0) == 0) found = cur.substr(7);
    else if (!cur.empty()) offered.push_back(cur);
  }
  return found;
}

const char* content_type_of(const std::filesystem::path& p) {
  const auto e = p.extension().string();
  if (e == ".html") return "text/html; charset=utf-8";
  if (e == ".js" || e == ".mjs") return "text/javascript; charset=utf-8";
  if (e == ".css") return "text/css; charset=utf-8";
  if (e == ".json") return "application/json";
  if (e == ".svg") return "image/svg+xml";
  if (e == ".png") return "image/png";
  if (e == ".ico") return "image/x-icon";
  if (e == ".woff2") return "font/woff2";
  if (e == ".map") return "application/json";
  if (e == ".webmanifest") return "application/manifest+json";
  if (e == ".txt") return "text/plain; charset=utf-8";
  return "application/octet-stream";
}

}  // namespace

// One request in progress.
struct rest_api::ctx {
  rest_api& api;
  http_request req;
  respond_fn respond;
  std::string route;

  void send(http_response r) {
    api.record(req, route, r.status);
    r.headers.emplace_back("X-Request-Id", req.request_id);
    r.headers.emplace_back("X-D4GR-Replica", api.services().session_ctx.replica_id);
    api.add_cors(req.origin, r);
    respond(std::move(r));
  }
  void reply(int status, const json& body, std::vector<std::pair<std::string, std::string>> headers = {}) {
    http_response r;
    r.status = status;
    r.body = body.dump(-1, ' ', false, json::error_handler_t::replace);
    r.headers = std::move(headers);
    send(std::move(r));
  }
  void fail(const Problem& p) { send(api.problem_response(p, req)); }
};

http_response rest_api::problem_response(const Problem& p, const http_request& req) const {
  http_response r;
  r.status = p.status();
  r.content_type = "application/problem+json";
  // Replace, never throw: a refusal found before the target was parsed may quote raw bytes.
  r.body = api::problem_json(p, req.path, req.request_id).dump(-1, ' ', false, json::error_handler_t::replace);
  if (p.retry_after) r.headers.emplace_back("Retry-After", std::to_string(*p.retry_after));
  if (p.code == errc::unauthorized) r.headers.emplace_back("WWW-Authenticate", "Bearer realm=\"d4gr\"");
  return r;
}

void rest_api::record(const http_request& req, const std::string& route, int status) const {
  // Only known methods become labels: a client's made-up verb must not add series.
  static constexpr std::string_view known[] = {"GET", "HEAD", "POST", "PUT", "DELETE", "OPTIONS", "PATCH"};
  const bool is_known = std::find(std::begin(known), std::end(known), req.method) != std::end(known);
  const std::string method = is_known ? req.method : std::string("other");
  s_.stats.count_request(route, method, status);
  const bool probe = route == "/healthz" || route == "/readyz" || route == "/metrics";
  if (s_.config.access_log && (!probe || s_.config.access_log_probes) && s_.log.enabled(log_level::info))
    s_.log.info("request", {{"request_id", req.request_id},
                            {"method", method},
                            {"route", route},
                            {"status", status},
                            {"duration_ms", std::chrono::duration<double, std::milli>(
                                                std::chrono::steady_clock::now() - req.received)
                                                .count()}});
}

// ---- the route table ----

// One resource: its pattern ("{}" matches any one segment, passed to the
// handler), its metric label, the methods it answers and its body limit.
struct rest_api::route_def {
  using handler = void (*)(rest_api&, const std::shared_ptr<ctx>&, const std::vector<std::string>&);
  std::vector<std::string_view> pattern;
  std::string label;
  std::vector<std::pair<std::string_view, handler>> methods;
  bool domain_body = false;  // PUT bodies up to max_domain_bytes
  bool needs_ready = true;   // refused with 503 not_ready while restoring
};

const std::vector<rest_api::route_def>& rest_api::routes() {
  using P = const std::vector<std::string>&;
  using C = const std::shared_ptr<ctx>&;
  static const std::vector<route_def> table{
      {{"healthz"}, "/healthz", {{"GET", [](rest_api& a, C c, P) { a.health(*c); }}}, false, false},
      {{"readyz"}, "/readyz", {{"GET", [](rest_api& a, C c, P) { a.ready(*c); }}}, false, false},
      {{"metrics"}, "/metrics", {{"GET", [](rest_api& a, C c, P) { a.metrics_text(*c); }}}, false, false},
      {{"v1", "domains"}, "/v1/domains", {{"GET", [](rest_api& a, C c, P) { a.list_domains(*c); }}}},
      {{"v1", "domains", "{}"},
       "/v1/domains/{name}",
       {{"GET", [](rest_api& a, C c, P p) { a.get_domain(*c, p[0]); }},
        {"PUT", [](rest_api& a, C c, P p) { a.put_domain(c, p[0]); }}},
       true},
      {{"v1", "tokens"},
       "/v1/tokens",
       {{"GET", [](rest_api& a, C c, P) { a.list_tokens(*c); }}, {"POST", [](rest_api& a, C c, P) { a.create_token(c); }}}},
      {{"v1", "tokens", "{}"}, "/v1/tokens/{id}", {{"DELETE", [](rest_api& a, C c, P p) { a.revoke_token(*c, p[0]); }}}},
      {{"v1", "sessions"},
       "/v1/sessions",
       {{"GET", [](rest_api& a, C c, P) { a.list_sessions(*c); }},
        {"POST", [](rest_api& a, C c, P) { a.create_session(c); }}}},
      {{"v1", "sessions", "{}"},
       "/v1/sessions/{id}",
       {{"GET", [](rest_api& a, C c, P p) { a.get_session(*c, p[0]); }},
        {"DELETE", [](rest_api& a, C c, P p) { a.end_session(c, p[0]); }}}},
      {{"v1", "sessions", "{}", "events"},
       "/v1/sessions/{id}/events",
       {{"POST", [](rest_api& a, C c, P p) { a.post_event(c, p[0]); }}}},
      {{"v1", "sessions", "{}", "speech"},
       "/v1/sessions/{id}/speech",
       {{"POST", [](rest_api& a, C c, P p) { a.post_speech(c, p[0]); }}}},
      {{"v1", "sessions", "{}", "belief"},
       "/v1/sessions/{id}/belief",
       {{"GET", [](rest_api& a, C c, P p) { a.get_belief(c, p[0], false); }}}},
      {{"v1", "sessions", "{}", "next-instruction"},
       "/v1/sessions/{id}/next-instruction",
       {{"GET", [](rest_api& a, C c, P p) { a.get_belief(c, p[0], true); }}}},
      {{"v1", "sessions", "{}", "history"},
       "/v1/sessions/{id}/history",
       {{"GET", [](rest_api& a, C c, P p) { a.get_history(*c, p[0]); }}}},
      // Reached only without an Upgrade header (http_session hands upgrades to prepare_websocket).
      {{"v1", "sessions", "{}", "ws"},
       "/v1/sessions/{id}/ws",
       {{"GET", [](rest_api& a, C c, P p) { a.ws_without_upgrade(*c, p[0]); }}}},
  };
  return table;
}

const rest_api::route_def* rest_api::match(const std::vector<std::string>& segments, std::vector<std::string>& params) {
  for (const auto& r : routes()) {
    if (r.pattern.size() != segments.size()) continue;
    params.clear();
    bool ok = true;
    for (std::size_t i = 0; i < segments.size() && ok; ++i) {
      if (r.pattern[i] == "{}") params.push_back(segments[i]);
      else ok = r.pattern[i] == segments[i];
    }
    if (ok) return &r;
  }
  return nullptr;
}

std::string rest_api::route_of(const std::vector<std::string>& segments) {
  std::vector<std::string> params;
  if (const auto* r = match(segments, params)) return r->label;
  if (segments.empty() || segments[0] != "v1") return "static";
  return "unmatched";
}

std::size_t rest_api::body_limit(std::string_view method, const std::vector<std::string>& segments) const {
  std::vector<std::string> params;
  const auto* r = match(segments, params);
  const auto& l = s_.config.limits;
  return r && r->domain_body && method == "PUT" ? l.max_domain_bytes : l.max_body_bytes;
}

bool rest_api::origin_allowed(const std::string& origin) const {
  if (origin.empty() || s_.config.cors_origin.empty()) return false;
  std::string_view list = s_.config.cors_origin;
  while (!list.empty()) {
    const auto comma = list.find(',');
    std::string_view one = list.substr(0, comma);
    while (!one.empty() && one.front() == ' ') one.remove_prefix(1);
    while (!one.empty() && one.back() == ' ') one.remove_suffix(1);
    if (one == "*" || one == origin) return true;
    if (comma == std::string_view::npos) break;
    list.remove_prefix(comma + 1);
  }
  return false;
}

void rest_api::add_cors(const std::string& origin, http_response& r) const {
  if (!origin_allowed(origin)) return;
  r.headers.emplace_back("Access-Control-Allow-Origin", origin);
  r.headers.emplace_back("Vary", "Origin");
  r.headers.emplace_back("Access-Control-Expose-Headers", "Location, Retry-After, X-Request-Id, ETag, X-D4GR-Replica, X-D4GR-Owner");
}

namespace {
// Runs `f` and turns what it throws into the answer: a store that cannot be read now
// (PostgreSQL restarting, an I/O error) is a 503, never a bug.
template <class Fail, class F>
void guarded(logger& log, const http_request& req, const std::string& route, Fail&& fail, F&& f) {
  try {
    f();
  } catch (const storage::StorageError& ex) {
    log.warn("request: the store failed", {{"request_id", req.request_id}, {"route", route}, {"error", ex.what()}});
    fail(problem_of(ex.to_status(), "the store"));
  } catch (const std::exception& ex) {
    log.error("request failed", {{"request_id", req.request_id}, {"route", route}, {"error", ex.what()}});
    fail(Problem{errc::internal, "internal error"});
  }
}
}  // namespace

void rest_api::handle(http_request req, respond_fn respond) {
  auto c = std::make_shared<ctx>(ctx{*this, std::move(req), std::move(respond), {}});
  c->route = route_of(c->req.segments);
  auto run = [this, c] {
    guarded(s_.log, c->req, c->route, [&](const Problem& p) { c->fail(p); }, [&] { route(c); });
  };
  // Probes and static files never touch the store: answered at once, on the I/O thread.
  const bool store_free = c->route == "/healthz" || c->route == "/metrics" || c->route == "static";
  if (store_free) return run();
  net::post(s_.blocking, std::move(run));
}

std::shared_ptr<live_session> rest_api::served_here(ctx& c, const storage::SessionRecord& rec) {
  auto where = s_.sessions.locate(rec);
  if (!where) {
    c.fail(where.problem());
    return nullptr;
  }
  if (where->live) return where->live;
  // Another live replica owns it: the same request, there. 307 keeps the method and body.
  http_response r;
  r.status = 307;
  r.body = api::owner_redirect_json(rec.id, where->owner_id, where->owner_address + c.req.target).dump();
  r.headers.emplace_back("Location", where->owner_address + c.req.target);
  r.headers.emplace_back("X-D4GR-Owner", where->owner_id);
  s_.stats.redirects++;
  c.send(std::move(r));
  return nullptr;
}

void rest_api::route(std::shared_ptr<ctx> c) {
  // HEAD is GET without a body (http_session drops it); OPTIONS lists what is allowed.
  const std::string m = c->req.method == "HEAD" ? "GET" : c->req.method;
  std::vector<std::string> params;
  const route_def* r = match(c->req.segments, params);
  if (!r) {
    if (c->route == "static" && m == "GET") return static_file(*c);
    if (c->route == "static" && m == "OPTIONS") {
      http_response res;
      res.status = 204;
      res.headers.emplace_back("Allow", "GET, HEAD, OPTIONS");
      return c->send(std::move(res));
    }
    return c->fail({errc::not_found, "no resource at " + c->req.path});
  }
  std::string allowed;
  for (const auto& [name, h] : r->methods) {
    allowed += (allowed.empty() ? "" : ", ") + std::string(name);
    if (name == "GET") allowed += ", HEAD";
  }
  allowed += ", OPTIONS";
  if (m == "OPTIONS") {
    // A preflight (or a plain OPTIONS): what this resource answers.
    http_response res;
    res.status = 204;
    res.headers.emplace_back("Allow", allowed);
    if (origin_allowed(c->req.origin)) {
      res.headers.emplace_back("Access-Control-Allow-Methods", allowed);
      res.headers.emplace_back("Access-Control-Allow-Headers", "Authorization, Content-Type, X-Request-Id");
      res.headers.emplace_back("Access-Control-Max-Age", "600");
    }
    return c->send(std::move(res));
  }
  for (const auto& [name, h] : r->methods) {
    if (name != m) continue;
    if (r->needs_ready && !s_.life.restored()) return c->fail({errc::not_ready, "the server is still restoring sessions"});
    return h(*this, c, params);
  }
  http_response res = problem_response({errc::method_not_allowed, c->req.method + " is not allowed here (allowed: " + allowed + ")"}, c->req);
  res.headers.emplace_back("Allow", allowed);
  c->send(std::move(res));
}

void rest_api::ws_without_upgrade(ctx& c, const std::string& id) {
  auto who = authenticate(c);
  if (!who) return;
  if (!visible_session(c, *who, id)) return;
  http_response r = problem_response(
      {errc::invalid_parameter, "this endpoint is a WebSocket: send a GET with Upgrade: websocket"}, c.req);
  r.status = 426;
  // RFC 9457: the body's status must be the response's.
  if (auto body = json::parse(r.body, nullptr, false); body.is_object()) {
    body["status"] = r.status;
    r.body = body.dump();
  }
  r.headers.emplace_back("Upgrade", "websocket");
  c.send(std::move(r));
}

namespace {
// The secret a WebSocket upgrade presents: header, subprotocol or query.
std::string presented_secret(const http_request& req) {
  std::string secret = bearer_of(req.authorization);
  if (secret.empty()) {
    std::vector<std::string> offered;
    secret = bearer_of_protocols(req.websocket_protocols, offered);
    if (secret.empty())
      if (auto it = req.query.find("access_token"); it != req.query.end()) secret = it->second;
  }
  return secret;
}
}  // namespace

std::optional<principal> rest_api::authenticate(ctx& c, bool allow_query_token) {
  std::string secret = allow_query_token ? presented_secret(c.req) : bearer_of(c.req.authorization);
  if (secret.empty()) {
    c.fail({errc::unauthorized, allow_query_token
                                    ? "a bearer token is required (Authorization header, Sec-WebSocket-Protocol "
                                      "\"bearer.<token>\" or access_token)"
                                    : "a bearer token is required (Authorization: Bearer <token>)"});
    return std::nullopt;
  }
  auto who = s_.auth.authenticate(secret);
  if (!who) c.fail({errc::unauthorized, "the bearer token is unknown or revoked"});
  return who;
}

std::optional<storage::SessionRecord> rest_api::visible_session(ctx& c, const principal& who, const std::string& id) {
  auto rec = id.size() <= 64 ? s_.store.get_session(id) : std::nullopt;
  if (!rec || !who.can_read(rec->user_id)) {
    // The same answer for "unknown" and "not yours": ids do not leak.
    c.fail({errc::session_not_found, "no session " + id});
    return std::nullopt;
  }
  return rec;
}

// ---- health ----

void rest_api::health(ctx& c) { c.reply(200, {{"status", "ok"}}); }

void rest_api::ready(ctx& c) {
  if (!s_.session_ctx.accepting.load()) return c.fail({errc::shutting_down, "the server is shutting down"});
  if (!s_.life.restored()) {
    api::Problem p{errc::not_ready, "the server is " + std::string(to_string(s_.life.now())) + ": not serving yet"};
    p.retry_after = 1;
    return c.fail(p);
  }
  const auto health = s_.store.health();
  if (!health.writable) {
    // Reads still work, but a server that cannot make inputs durable must not get them.
    api::Problem p{errc::storage_unavailable, "the store cannot write: " + health.reason};
    p.retry_after = 5;
    return c.fail(p);
  }
  if (!s_.session_ctx.lease_fresh()) {
    // The lease lapsed (the database is unreachable from here): another replica may take
    // our sessions over; a balancer should send nothing new this way.
    api::Problem p{errc::storage_unavailable, "this replica cannot renew its ownership lease"};
    p.retry_after = 1;
    return c.fail(p);
  }
  const auto info = s_.store.info();
  c.reply(200, {{"status", "ready"},
                {"phase", to_string(s_.life.now())},
                {"replica", {{"id", s_.session_ctx.replica_id}, {"may_write", s_.session_ctx.lease_fresh()}}},
                {"sessions_open", s_.sessions.size()},
                {"store", {{"schema_version", info.schema_version},
                           {"journal_mode", info.journal_mode},
                           {"synchronous", info.synchronous},
                           {"foreign_keys", info.foreign_keys},
                           {"writable", true}}},
                {"domains", s_.domains.all().size()}});
}

void rest_api::metrics_text(ctx& c) {
  http_response r;
  r.content_type = "text/plain; version=0.0.4; charset=utf-8";
  r.body = s_.stats.render(s_.store.writer_stats(), s_.store.health());
  c.send(std::move(r));
}

// ---- domains ----

void rest_api::list_domains(ctx& c) {
  if (!authenticate(c)) return;
  json arr = json::array();
  for (const auto& d : s_.domains.all()) arr.push_back(api::domain_summary_json(*d));
  c.reply(200, {{"domains", std::move(arr)}});
}

void rest_api::get_domain(ctx& c, const std::string& name) {
  if (!authenticate(c)) return;
  auto d = s_.domains.find(name);
  if (!d) return c.fail({errc::domain_not_found, "no domain named \"" + name + "\""});
  c.reply(200, api::domain_to_json(*d));
}

void rest_api::put_domain(std::shared_ptr<ctx> c, const std::string& name) {
  auto who = authenticate(*c);
  if (!who) return;
  if (!who->admin()) return c->fail({errc::forbidden, "only an admin token may load domains"});
  if (!api::valid_domain_name(name))
    return c->fail({errc::invalid_parameter, "a domain name is " + std::string(api::kDomainNameRule), "name"});
  auto limits = json_limits(s_.config.limits);
  limits.max_depth = std::max(limits.max_depth, 32);
  auto doc = api::parse_document(c->req.body, limits);
  if (!doc) return c->fail(doc.problem());
  // On the blocking pool already (handle): the durable write runs here, off the I/O threads.
  std::invoke([this, c, name, body = std::move(doc.value())]() {
    bool created = false;
    if (auto p = s_.domains.put(name, body, created)) return c->fail(*p);
    s_.log.info("domain loaded", {{"domain", name}, {"created", created}, {"request_id", c->req.request_id}});
    c->reply(created ? 201 : 200, {{"name", name}, {"created", created}},
             {{"Location", "/v1/domains/" + name}});
  });
}

// ---- sessions ----

void rest_api::create_session(std::shared_ptr<ctx> c) {
  auto who = authenticate(*c);
  if (!who) return;
  if (who->scope == storage::TokenScope::caregiver)
    return c->fail({errc::forbidden, "a caregiver token is read-only: it cannot create sessions"});
  auto doc = api::parse_document(c->req.body, json_limits(s_.config.limits));
  if (!doc) return c->fail(doc.problem());
  auto req = api::parse_create_session(*doc, json_limits(s_.config.limits));
  if (!req) return c->fail(req.problem());
  std::string user;
  if (auto du = who->device_user()) {
    if (req->user_id && *req->user_id != *du)
      return c->fail({errc::forbidden, "a device token acts only for its own user", "/user_id"});
    user = *du;
  } else {
    if (!req->user_id) return c->fail({errc::missing_field, "/user_id is required with an admin token", "/user_id"});
    user = *req->user_id;
  }
  if (!s_.session_ctx.accepting.load()) return c->fail({errc::shutting_down, "the server is shutting down"});
  std::invoke([this, c, request = std::move(req.value()), user]() {
    auto rec = s_.sessions.create(request, user);
    if (!rec) return c->fail(rec.problem());
    s_.log.info("session created", {{"session_id", rec->id}, {"domain", rec->domain}, {"policy", rec->policy},
                                    {"seed", rec->seed}, {"request_id", c->req.request_id}});
    c->reply(201, api::session_json(*rec), {{"Location", "/v1/sessions/" + rec->id}});
  });
}

void rest_api::list_sessions(ctx& c) {
  auto who = authenticate(c);
  if (!who) return;
  storage::SessionFilter f;
  auto q = c.req.query;
  if (auto it = q.find("user_id"); it != q.end()) {
    if (who->admin() || who->users.count(it->second)) f.user_ids = std::set<std::string>{it->second};
    else f.user_ids = std::set<std::string>{};  // nothing visible: an empty list, not an error
  } else if (!who->admin()) {
    f.user_ids = who->users;
  }
  if (auto it = q.find("status"); it != q.end()) {
    auto st = storage::parse_session_status(it->second);
    if (!st) return c.fail({errc::invalid_parameter, "status must be open or ended", "?status"});
    f.status = st;
  }
  f.limit = 100;
  if (auto it = q.find("limit"); it != q.end()) {
    auto v = parse_int(it->second);
    if (!v || *v < 1 || *v > s_.config.limits.max_page)
      return c.fail({errc::invalid_parameter, "limit must be an integer in [1, " + std::to_string(s_.config.limits.max_page) + "]", "?limit"});
    f.limit = *v;
  }
  if (auto it = q.find("offset"); it != q.end()) {
    auto v = parse_int(it->second);
    if (!v || *v < 0) return c.fail({errc::invalid_parameter, "offset must be a non-negative integer", "?offset"});
    f.offset = *v;
  }
  json arr = json::array();
  for (const auto& r : s_.store.list_sessions(f)) arr.push_back(api::session_json(r));
  c.reply(200, {{"sessions", std::move(arr)}, {"limit", f.limit}, {"offset", f.offset}});
}

void rest_api::get_session(ctx& c, const std::string& id) {
  auto who = authenticate(c);
  if (!who) return;
  auto rec = visible_session(c, *who, id);
  if (!rec) return;
  c.reply(200, api::session_json(*rec));
}

void rest_api::end_session(std::shared_ptr<ctx> c, const std::string& id) {
  auto who = authenticate(*c);
  if (!who) return;
  auto rec = visible_session(*c, *who, id);
  if (!rec) return;
  if (!who->can_write(rec->user_id)) return c->fail({errc::forbidden, "this token may read this session but not end it"});
  if (rec->status == storage::SessionStatus::ended) return c->fail({errc::session_ended, "session " + id + " has already ended"});
  auto live = served_here(*c, *rec);
  if (!live) return;
  live->submit_end([this, c, id](step_reply r) {
    if (r.problem) return c->fail(*r.problem);
    auto rec = s_.store.get_session(id);
    c->reply(200, rec ? api::session_json(*rec) : r.body);
  });
}

std::shared_ptr<live_session> rest_api::writable_session(ctx& c, const std::string& id, const char* what) {
  auto who = authenticate(c);
  if (!who) return nullptr;
  auto rec = visible_session(c, *who, id);
  if (!rec) return nullptr;
  if (!who->can_write(rec->user_id)) {
    c.fail({errc::forbidden, "this token may read this session but not send to it"});
    return nullptr;
  }
  if (rec->status == storage::SessionStatus::ended && !s_.sessions.find(id)) {
    c.fail({errc::session_ended, "session " + id + " has ended; it accepts no more " + what});
    return nullptr;
  }
  return served_here(c, *rec);
}

void rest_api::post_event(std::shared_ptr<ctx> c, const std::string& id) {
  auto live = writable_session(*c, id, "events");
  if (!live) return;
  auto doc = api::parse_document(c->req.body, json_limits(s_.config.limits));
  if (!doc) return c->fail(doc.problem());
  auto ev = api::parse_sensor_event(*doc, live->domain());
  if (!ev) return c->fail(ev.problem());
  live->submit_sensor(std::move(ev.value()), nullptr, "http", [c](step_reply r) {
    if (r.problem) return c->fail(*r.problem);
    c->reply(200, r.body);
  });
}

void rest_api::post_speech(std::shared_ptr<ctx> c, const std::string& id) {
  auto live = writable_session(*c, id, "speech");
  if (!live) return;
  auto doc = api::parse_document(c->req.body, json_limits(s_.config.limits));
  if (!doc) return c->fail(doc.problem());
  auto sp = api::parse_speech(*doc, json_limits(s_.config.limits));
  if (!sp) return c->fail(sp.problem());
  live->submit_speech(std::move(sp->text), nullptr, "http", [c](step_reply r) {
    if (r.problem) return c->fail(*r.problem);
    c->reply(200, r.body);
  });
}

void rest_api::get_belief(std::shared_ptr<ctx> c, const std::string& id, bool next_instruction) {
  auto who = authenticate(*c);
  if (!who) return;
  auto rec = visible_session(*c, *who, id);
  if (!rec) return;
  auto live = served_here(*c, *rec);
  if (!live) return;
  live->snapshot([c, id, next_instruction](session_snapshot s) {
    json body = next_instruction ? *s.next_instruction : *s.belief;
    body["session_id"] = id;
    body["last_seq"] = s.last_seq;  // the session's last seq (`seq` only ever names an event's own)
    c->reply(200, body);
  });
}

void rest_api::get_history(ctx& c, const std::string& id) {
  auto who = authenticate(c);
  if (!who) return;
  auto rec = visible_session(c, *who, id);
  if (!rec) return;
  std::int64_t after = 0, limit = 100;
  if (auto it = c.req.query.find("after"); it != c.req.query.end()) {
    auto v = parse_int(it->second);
    if (!v || *v < 0) return c.fail({errc::invalid_parameter, "after must be a non-negative integer", "?after"});
    after = *v;
  }
  if (auto it = c.req.query.find("limit"); it != c.req.query.end()) {
    auto v = parse_int(it->second);
    if (!v || *v < 1 || *v > s_.config.limits.max_page)
      return c.fail({errc::invalid_parameter, "limit must be an integer in [1, " + std::to_string(s_.config.limits.max_page) + "]", "?limit"});
    limit = *v;
  }
  auto rows = s_.store.history(id, after, limit + 1);
  const bool more = static_cast<std::int64_t>(rows.size()) > limit;
  if (more) rows.resize(static_cast<std::size_t>(limit));
  std::vector<api::HistoryItem> items;
  items.reserve(rows.size());
  for (const auto& r : rows) items.push_back({r.seq, r.time_ms, r.kind, r.payload});
  c.reply(200, api::history_page_json(id, items, more));
}

// ---- tokens ----

void rest_api::create_token(std::shared_ptr<ctx> c) {
  auto who = authenticate(*c);
  if (!who) return;
  if (!who->admin()) return c->fail({errc::forbidden, "only an admin token may manage tokens"});
  auto doc = api::parse_document(c->req.body, json_limits(s_.config.limits));
  if (!doc) return c->fail(doc.problem());
  auto request = api::parse_create_token(*doc, json_limits(s_.config.limits));
  if (!request) return c->fail(request.problem());
  const auto scope = storage::parse_token_scope(api::to_string(request->scope));
  if (!scope) return c->fail({errc::internal, "unknown token scope"});
  std::vector<std::string> users = request->user_ids;
  std::string label = request->label;
  std::invoke([this, c, scope = *scope, users, label]() {
    storage::Status st;
    auto t = server::create_token(s_.store, scope, users, label, st);
    if (!t) return c->fail(problem_of(st, "the token"));
    s_.log.info("token created", {{"token_id", t->id}, {"scope", storage::to_string(scope)}, {"request_id", c->req.request_id}});
    c->reply(201, api::created_token_json(t->id, t->secret, storage::to_string(scope), users, label));
  });
}

void rest_api::list_tokens(ctx& c) {
  auto who = authenticate(c);
  if (!who) return;
  if (!who->admin()) return c.fail({errc::forbidden, "only an admin token may manage tokens"});
  json arr = json::array();
  for (const auto& t : s_.store.list_tokens()) arr.push_back(api::token_json(t));
  c.reply(200, {{"tokens", std::move(arr)}});
}

void rest_api::revoke_token(ctx& c, const std::string& id) {
  auto who = authenticate(c);
  if (!who) return;
  if (!who->admin()) return c.fail({errc::forbidden, "only an admin token may manage tokens"});
  using namespace std::chrono;
  auto st = s_.store.revoke_token(id, duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count());
  if (st.code() == storage::errc::not_found) return c.fail({errc::not_found, "no token " + id});
  if (!st.ok()) return c.fail(problem_of(st, "the token"));
  c.reply(200, {{"id", id}, {"revoked", true}});
}

// ---- the web client ----

void rest_api::static_file(ctx& c) {
  namespace fs = std::filesystem;
  if (s_.web_root.empty()) return c.fail({errc::not_found, "no resource at " + c.req.path});
  const auto file = resolve_static(s_.web_root, c.req.segments);
  if (!file) return c.fail({errc::not_found, "no resource at " + c.req.path});
  std::error_code ec;
  const auto size = fs::file_size(*file, ec);
  const auto mtime = fs::last_write_time(*file, ec);
  if (ec) return c.fail({errc::not_found, "no resource at " + c.req.path});
  // A validator from size and modification time: cheap, and changes whenever the file does.
  const auto mtime_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(mtime.time_since_epoch()).count();
  char etag[64];
  std::snprintf(etag, sizeof etag, "\"%llx-%llx\"", static_cast<unsigned long long>(size),
                static_cast<unsigned long long>(mtime_ns));
  const auto sys = std::chrono::file_clock::to_sys(mtime);
  const std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::time_point_cast<std::chrono::system_clock::duration>(sys));
  std::tm tm{};
  gmtime_r(&t, &tm);
  char date[64];
  std::strftime(date, sizeof date, "%a, %d %b %Y %H:%M:%S GMT", &tm);
  http_response r;
  r.content_type = content_type_of(*file);
  r.cache_control = "no-cache";  // revalidate with the ETag: a deploy shows at once
  r.headers.emplace_back("ETag", etag);
  r.headers.emplace_back("Last-Modified", date);
  if (!c.req.if_none_match.empty() && (c.req.if_none_match == etag || c.req.if_none_match == "*")) {
    r.status = 304;
    r.content_type.clear();
    return c.send(std::move(r));
  }
  r.file = file->string();
  c.send(std::move(r));
}

// ---- WebSocket upgrade ----

void rest_api::prepare_websocket(http_request req, respond_fn respond, std::function<void(ws_plan)> accept) {
  auto c = std::make_shared<ctx>(ctx{*this, std::move(req), std::move(respond), "/v1/sessions/{id}/ws"});
  net::post(s_.blocking, [this, c, accept = std::move(accept)] {
    std::optional<ws_plan> plan;
    guarded(s_.log, c->req, c->route, [&](const Problem& p) { c->fail(p); }, [&] { plan = plan_websocket(*c); });
    if (plan) accept(std::move(*plan));
  });
}

std::optional<ws_plan> rest_api::plan_websocket(ctx& c) {
  const auto& req = c.req;
  const auto& seg = req.segments;
  if (!(seg.size() == 4 && seg[0] == "v1" && seg[1] == "sessions" && seg[3] == "ws")) {
    c.fail({errc::not_found, "WebSocket upgrades are served at /v1/sessions/{id}/ws"});
    return std::nullopt;
  }
  if (!s_.life.restored()) {
    c.fail({errc::not_ready, "the server is still restoring sessions"});
    return std::nullopt;
  }
  if (!s_.session_ctx.accepting.load()) {
    c.fail({errc::shutting_down, "the server is shutting down"});
    return std::nullopt;
  }
  auto who = authenticate(c, /*allow_query_token=*/true);
  if (!who) return std::nullopt;
  auto rec = visible_session(c, *who, seg[2]);
  if (!rec) return std::nullopt;
  ws_plan plan;
  if (auto it = req.query.find("after"); it != req.query.end()) {
    auto v = parse_int(it->second);
    if (!v || *v < 0) {
      c.fail({errc::invalid_parameter, "after must be a non-negative integer", "?after"});
      return std::nullopt;
    }
    plan.after = *v;
  }
  plan.session = served_here(c, *rec);
  if (!plan.session) return std::nullopt;
  plan.read_only = !who->can_write(rec->user_id);
  std::vector<std::string> offered;
  const std::string bearer = bearer_of_protocols(req.websocket_protocols, offered);
  if (std::find(offered.begin(), offered.end(), "d4gr.v1") != offered.end()) plan.subprotocol = "d4gr.v1";
  else if (!bearer.empty()) plan.subprotocol = "bearer." + bearer;  // a browser needs one of its offers back
  plan.token_id = who->token_id;
  plan.token_secret = presented_secret(req);
  plan.request_id = req.request_id;
  return plan;
}

}  // namespace d4gr::server
