#include "rest_api.hpp"

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "d4gr/api/domain_json.hpp"
#include "d4gr/api/messages.hpp"

namespace d4gr::server {

using nlohmann::json;
using api::errc;
using api::Problem;

namespace {

std::vector<std::string> segments(const std::string& path) {
  std::vector<std::string> out;
  std::string cur;
  for (std::size_t i = 1; i <= path.size(); ++i) {
    if (i == path.size() || path[i] == '/') {
      out.push_back(cur);
      cur.clear();
    } else {
      cur.push_back(path[i]);
    }
  }
  if (!out.empty() && out.back().empty()) out.pop_back();  // trailing slash
  return out;
}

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

bool valid_name(const std::string& s) {
  return !s.empty() && s.size() <= 64 &&
         std::all_of(s.begin(), s.end(), [](char c) { return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_'; });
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
  return "application/octet-stream";
}

json token_json(const storage::TokenRecord& t) {
  json j{{"id", t.id}, {"scope", storage::to_string(t.scope)}, {"user_ids", t.user_ids}, {"label", t.label},
         {"created_at", t.created_at_ms}};
  j["revoked_at"] = t.revoked_at_ms ? json(*t.revoked_at_ms) : json(nullptr);
  return j;
}

}  // namespace

json session_json(const storage::SessionRecord& r) {
  json j{{"id", r.id},
         {"user_id", r.user_id},
         {"domain", r.domain},
         {"policy", r.policy},
         {"seed", r.seed},
         {"status", storage::to_string(r.status)},
         {"created_at", r.created_at_ms},
         {"last_seq", r.last_seq}};
  j["sensor_reliability"] = r.sensor_reliability ? json(*r.sensor_reliability) : json(nullptr);
  j["ended_at"] = r.ended_at_ms ? json(*r.ended_at_ms) : json(nullptr);
  return j;
}

// One request in progress.
struct rest_api::ctx {
  rest_api& api;
  http_request req;
  respond_fn respond;
  std::string route;

  void send(http_response r) {
    api.record(req, route, r.status);
    r.headers.emplace_back("X-Request-Id", req.request_id);
    respond(std::move(r));
  }
  void reply(int status, const json& body, std::vector<std::pair<std::string, std::string>> headers = {}) {
    http_response r;
    r.status = status;
    r.body = body.dump();
    r.headers = std::move(headers);
    send(std::move(r));
  }
  void fail(const Problem& p) { send(api.problem_response(p, req)); }
};

http_response rest_api::problem_response(const Problem& p, const http_request& req) const {
  http_response r;
  r.status = p.status();
  r.content_type = "application/problem+json";
  r.body = api::problem_json(p, req.path, req.request_id).dump();
  if (p.retry_after) r.headers.emplace_back("Retry-After", std::to_string(*p.retry_after));
  if (p.code == errc::unauthorized) r.headers.emplace_back("WWW-Authenticate", "Bearer realm=\"d4gr\"");
  return r;
}

void rest_api::record(const http_request& req, const std::string& route, int status) const {
  s_.stats.count_request(route, req.method, status);
  if (s_.config.access_log && s_.log.enabled(log_level::info))
    s_.log.info("request", {{"request_id", req.request_id},
                            {"method", req.method},
                            {"route", route},
                            {"status", status},
                            {"duration_ms", std::chrono::duration<double, std::milli>(
                                                std::chrono::steady_clock::now() - req.received)
                                                .count()}});
}

std::string rest_api::route_of(const std::string& method, const std::string& path) {
  (void)method;
  auto seg = segments(path);
  if (seg.empty()) return "/";
  if (seg.size() == 1 && (seg[0] == "healthz" || seg[0] == "readyz" || seg[0] == "metrics")) return "/" + seg[0];
  if (seg[0] != "v1") return "static";
  if (seg.size() >= 2 && seg[1] == "domains") return seg.size() == 2 ? "/v1/domains" : "/v1/domains/{name}";
  if (seg.size() >= 2 && seg[1] == "tokens") return seg.size() == 2 ? "/v1/tokens" : "/v1/tokens/{id}";
  if (seg.size() >= 2 && seg[1] == "sessions") {
    if (seg.size() == 2) return "/v1/sessions";
    if (seg.size() == 3) return "/v1/sessions/{id}";
    if (seg.size() == 4) return "/v1/sessions/{id}/" + seg[3];
  }
  return "unmatched";
}

void rest_api::handle(http_request req, respond_fn respond) {
  auto c = std::make_shared<ctx>(ctx{*this, std::move(req), std::move(respond), {}});
  c->route = route_of(c->req.method, c->req.path);
  try {
    route(c);
  } catch (const std::exception& ex) {
    s_.log.error("request failed", {{"request_id", c->req.request_id}, {"error", ex.what()}});
    c->fail({errc::internal, "internal error"});
  }
}

void rest_api::route(std::shared_ptr<ctx> c) {
  const auto seg = segments(c->req.path);
  const std::string& m = c->req.method;
  auto allow = [&](std::initializer_list<const char*> methods) {
    for (auto x : methods)
      if (m == x) return true;
    std::string list;
    for (auto x : methods) list += (list.empty() ? "" : ", ") + std::string(x);
    http_response r = problem_response({errc::method_not_allowed, m + " is not allowed here (allowed: " + list + ")"}, c->req);
    r.headers.emplace_back("Allow", list);
    c->send(std::move(r));
    return false;
  };
  if (seg.size() == 1 && seg[0] == "healthz") return allow({"GET"}) ? health(*c) : void();
  if (seg.size() == 1 && seg[0] == "readyz") return allow({"GET"}) ? ready(*c) : void();
  if (seg.size() == 1 && seg[0] == "metrics") return allow({"GET"}) ? metrics_text(*c) : void();
  if (seg.empty() || seg[0] != "v1") {
    if (m == "GET") return static_file(*c);
    return c->fail({errc::not_found, "no resource at " + c->req.path});
  }
  if (!s_.ready.load()) return c->fail({errc::not_ready, "the server is still restoring sessions"});
  if (seg.size() >= 2 && seg[1] == "domains") {
    if (seg.size() == 2) return allow({"GET"}) ? list_domains(*c) : void();
    if (seg.size() == 3) {
      if (!allow({"GET", "PUT"})) return;
      return m == "GET" ? get_domain(*c, seg[2]) : put_domain(c, seg[2]);
    }
  }
  if (seg.size() >= 2 && seg[1] == "tokens") {
    if (seg.size() == 2) {
      if (!allow({"GET", "POST"})) return;
      return m == "GET" ? list_tokens(*c) : create_token(c);
    }
    if (seg.size() == 3) return allow({"DELETE"}) ? revoke_token(*c, seg[2]) : void();
  }
  if (seg.size() >= 2 && seg[1] == "sessions") {
    if (seg.size() == 2) {
      if (!allow({"GET", "POST"})) return;
      return m == "GET" ? list_sessions(*c) : create_session(c);
    }
    const std::string& id = seg[2];
    if (seg.size() == 3) {
      if (!allow({"GET", "DELETE"})) return;
      return m == "GET" ? get_session(*c, id) : end_session(c, id);
    }
    if (seg.size() == 4) {
      const std::string& what = seg[3];
      if (what == "events") return allow({"POST"}) ? post_event(c, id) : void();
      if (what == "speech") return allow({"POST"}) ? post_speech(c, id) : void();
      if (what == "belief") return allow({"GET"}) ? get_belief(c, id, false) : void();
      if (what == "next-instruction") return allow({"GET"}) ? get_belief(c, id, true) : void();
      if (what == "history") return allow({"GET"}) ? get_history(*c, id) : void();
      if (what == "ws") {
        // Reached only without an Upgrade header.
        if (!allow({"GET"})) return;
        auto who = authenticate(*c);
        if (!who) return;
        if (!visible_session(*c, *who, id)) return;
        http_response r = problem_response(
            {errc::invalid_parameter, "this endpoint is a WebSocket: send a GET with Upgrade: websocket"}, c->req);
        r.status = 426;
        // RFC 9457: the body's status must be the response's.
        if (auto body = json::parse(r.body, nullptr, false); body.is_object()) {
          body["status"] = r.status;
          r.body = body.dump();
        }
        r.headers.emplace_back("Upgrade", "websocket");
        return c->send(std::move(r));
      }
    }
  }
  c->fail({errc::not_found, "no resource at " + c->req.path});
}

std::optional<principal> rest_api::authenticate(ctx& c, bool allow_query_token) {
  std::string secret = bearer_of(c.req.authorization);
  if (secret.empty() && allow_query_token) {
    std::vector<std::string> offered;
    secret = bearer_of_protocols(c.req.websocket_protocols, offered);
    if (secret.empty())
      if (auto it = c.req.query.find("access_token"); it != c.req.query.end()) secret = it->second;
  }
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
  if (!s_.ready.load()) return c.fail({errc::not_ready, "the server is still restoring sessions"});
  const auto info = s_.store.info();
  c.reply(200, {{"status", "ready"},
                {"sessions_open", s_.sessions.size()},
                {"store", {{"schema_version", info.schema_version},
                           {"journal_mode", info.journal_mode},
                           {"synchronous", info.synchronous},
                           {"foreign_keys", info.foreign_keys}}},
                {"domains", s_.domains.all().size()}});
}

void rest_api::metrics_text(ctx& c) {
  http_response r;
  r.content_type = "text/plain; version=0.0.4; charset=utf-8";
  r.body = s_.stats.render(s_.store.writer_stats());
  c.send(std::move(r));
}

// ---- domains ----

void rest_api::list_domains(ctx& c) {
  if (!authenticate(c)) return;
  json arr = json::array();
  for (const auto& d : s_.domains.all()) {
    json goals = json::array();
    for (MethodId g : d->goals)
      goals.push_back({{"name", d->methods[static_cast<std::size_t>(g)].name}, {"text", d->methods[static_cast<std::size_t>(g)].text}});
    std::size_t sensors = 0;
    for (const auto& a : d->attributes) sensors += a.has_sensor ? 1 : 0;
    arr.push_back({{"name", d->name}, {"title", d->title}, {"goals", std::move(goals)},
                   {"steps", d->steps.size()}, {"sensors", sensors}, {"default_reliability", d->default_reliability}});
  }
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
  if (!valid_name(name))
    return c->fail({errc::invalid_parameter, "a domain name is 1 to 64 characters of a-z, 0-9 and _", "name"});
  auto limits = json_limits(s_.config.limits);
  limits.max_depth = std::max(limits.max_depth, 32);
  auto doc = api::parse_document(c->req.body, limits);
  if (!doc) return c->fail(doc.problem());
  net::post(s_.workers, [this, c, name, body = std::move(doc.value())]() {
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
  net::post(s_.workers, [this, c, request = std::move(req.value()), user]() {
    auto rec = s_.sessions.create(request, user);
    if (!rec) return c->fail(rec.problem());
    s_.log.info("session created", {{"session_id", rec->id}, {"domain", rec->domain}, {"policy", rec->policy},
                                    {"seed", rec->seed}, {"request_id", c->req.request_id}});
    c->reply(201, session_json(*rec), {{"Location", "/v1/sessions/" + rec->id}});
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
  for (const auto& r : s_.store.list_sessions(f)) arr.push_back(session_json(r));
  c.reply(200, {{"sessions", std::move(arr)}, {"limit", f.limit}, {"offset", f.offset}});
}

void rest_api::get_session(ctx& c, const std::string& id) {
  auto who = authenticate(c);
  if (!who) return;
  auto rec = visible_session(c, *who, id);
  if (!rec) return;
  c.reply(200, session_json(*rec));
}

void rest_api::end_session(std::shared_ptr<ctx> c, const std::string& id) {
  auto who = authenticate(*c);
  if (!who) return;
  auto rec = visible_session(*c, *who, id);
  if (!rec) return;
  if (!who->can_write(rec->user_id)) return c->fail({errc::forbidden, "this token may read this session but not end it"});
  if (rec->status == storage::SessionStatus::ended) return c->fail({errc::session_ended, "session " + id + " has already ended"});
  auto live = s_.sessions.find(id);
  if (!live) return c->fail({errc::internal, "session " + id + " is not loaded on this server"});
  live->submit_end([this, c, id](step_reply r) {
    if (r.problem) return c->fail(*r.problem);
    auto rec = s_.store.get_session(id);
    c->reply(200, rec ? session_json(*rec) : r.body);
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
  auto live = s_.sessions.find(id);
  if (!live) {
    if (rec->status == storage::SessionStatus::ended)
      c.fail({errc::session_ended, "session " + id + " has ended; it accepts no more " + what});
    else
      c.fail({errc::internal, "session " + id + " is not loaded on this server"});
  }
  return live;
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
  auto live = s_.sessions.find(id);
  if (!live) {
    if (rec->status == storage::SessionStatus::ended)
      return c->fail({errc::session_ended, "session " + id + " has ended; its history is at /v1/sessions/" + id + "/history"});
    return c->fail({errc::internal, "session " + id + " is not loaded on this server"});
  }
  live->snapshot([c, id, next_instruction](session_snapshot s) {
    json body = next_instruction ? *s.next_instruction : *s.belief;
    body["session_id"] = id;
    body["seq"] = s.last_seq;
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
  const json& b = *doc;
  if (!b.is_object()) return c->fail({errc::wrong_type, "the body must be an object", ""});
  for (auto it = b.begin(); it != b.end(); ++it)
    if (it.key() != "scope" && it.key() != "user_ids" && it.key() != "label")
      return c->fail({errc::unknown_field, "unknown member \"" + it.key() + "\" (allowed: scope, user_ids, label)",
                      api::pointer_append("", it.key())});
  if (!b.contains("scope")) return c->fail({errc::missing_field, "/scope is required", "/scope"});
  if (!b["scope"].is_string()) return c->fail({errc::wrong_type, "/scope must be a string", "/scope"});
  auto scope = storage::parse_token_scope(b["scope"].get<std::string>());
  if (!scope) return c->fail({errc::invalid_value, "/scope must be admin, device or caregiver", "/scope"});
  std::vector<std::string> users;
  if (b.contains("user_ids")) {
    if (!b["user_ids"].is_array()) return c->fail({errc::wrong_type, "/user_ids must be an array of strings", "/user_ids"});
    for (std::size_t i = 0; i < b["user_ids"].size(); ++i) {
      const auto& u = b["user_ids"][i];
      if (!u.is_string() || u.get<std::string>().empty())
        return c->fail({errc::wrong_type, "a user id must be a non-empty string", api::pointer_append("/user_ids", i)});
      users.push_back(u.get<std::string>());
    }
  }
  if (*scope == storage::TokenScope::admin && !users.empty())
    return c->fail({errc::invalid_value, "an admin token has no users", "/user_ids"});
  if (*scope == storage::TokenScope::device && users.size() != 1)
    return c->fail({errc::invalid_value, "a device token has exactly one user", "/user_ids"});
  std::string label;
  if (b.contains("label")) {
    if (!b["label"].is_string()) return c->fail({errc::wrong_type, "/label must be a string", "/label"});
    label = b["label"].get<std::string>();
  }
  net::post(s_.workers, [this, c, scope = *scope, users, label]() {
    std::string err;
    auto t = server::create_token(s_.store, scope, users, label, err);
    if (!t) return c->fail({errc::internal, "could not store the token: " + err});
    s_.log.info("token created", {{"token_id", t->id}, {"scope", storage::to_string(scope)}, {"request_id", c->req.request_id}});
    c->reply(201, {{"id", t->id}, {"token", t->secret}, {"scope", storage::to_string(scope)}, {"user_ids", users}, {"label", label}});
  });
}

void rest_api::list_tokens(ctx& c) {
  auto who = authenticate(c);
  if (!who) return;
  if (!who->admin()) return c.fail({errc::forbidden, "only an admin token may manage tokens"});
  json arr = json::array();
  for (const auto& t : s_.store.list_tokens()) arr.push_back(token_json(t));
  c.reply(200, {{"tokens", std::move(arr)}});
}

void rest_api::revoke_token(ctx& c, const std::string& id) {
  auto who = authenticate(c);
  if (!who) return;
  if (!who->admin()) return c.fail({errc::forbidden, "only an admin token may manage tokens"});
  using namespace std::chrono;
  auto st = s_.store.revoke_token(id, duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count());
  if (st.code() == storage::errc::not_found) return c.fail({errc::not_found, "no token " + id});
  if (!st.ok()) return c.fail({errc::internal, st.to_string()});
  c.reply(200, {{"id", id}, {"revoked", true}});
}

// ---- the web client ----

void rest_api::static_file(ctx& c) {
  namespace fs = std::filesystem;
  if (s_.config.web.empty()) return c.fail({errc::not_found, "no resource at " + c.req.path});
  std::string rel = c.req.path == "/" ? "index.html" : c.req.path.substr(1);
  if (rel.find("..") != std::string::npos) return c.fail({errc::not_found, "no resource at " + c.req.path});
  fs::path p = fs::path(s_.config.web) / rel;
  std::error_code ec;
  if (fs::is_directory(p, ec)) p /= "index.html";
  if (!fs::is_regular_file(p, ec) || fs::file_size(p, ec) > 16 * 1024 * 1024)
    return c.fail({errc::not_found, "no resource at " + c.req.path});
  std::ifstream in(p, std::ios::binary);
  std::ostringstream body;
  body << in.rdbuf();
  http_response r;
  r.content_type = content_type_of(p);
  r.body = body.str();
  c.send(std::move(r));
}

// ---- WebSocket upgrade ----

std::optional<ws_plan> rest_api::prepare_websocket(const http_request& req, const respond_fn& respond) {
  ctx c{*this, req, respond, "/v1/sessions/{id}/ws"};
  auto seg = segments(req.path);
  if (!(seg.size() == 4 && seg[0] == "v1" && seg[1] == "sessions" && seg[3] == "ws")) {
    c.fail({errc::not_found, "WebSocket upgrades are served at /v1/sessions/{id}/ws"});
    return std::nullopt;
  }
  if (!s_.ready.load()) {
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
  plan.session = s_.sessions.find(rec->id);
  if (!plan.session) {
    if (rec->status == storage::SessionStatus::ended)
      c.fail({errc::session_ended, "session " + rec->id + " has ended; its history is at /v1/sessions/" + rec->id + "/history"});
    else
      c.fail({errc::internal, "session " + rec->id + " is not loaded on this server"});
    return std::nullopt;
  }
  plan.read_only = !who->can_write(rec->user_id);
  std::vector<std::string> offered;
  const std::string bearer = bearer_of_protocols(req.websocket_protocols, offered);
  if (std::find(offered.begin(), offered.end(), "d4gr.v1") != offered.end()) plan.subprotocol = "d4gr.v1";
  else if (!bearer.empty()) plan.subprotocol = "bearer." + bearer;  // a browser needs one of its offers back
  plan.token_id = who->token_id;
  plan.request_id = req.request_id;
  return plan;
}

}  // namespace d4gr::server
