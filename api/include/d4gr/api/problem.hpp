// d4gr/api/problem.hpp — the one error vocabulary of the wire contract.
//
// Every way a request can be refused is one value of `api::errc`. The server
// builds a `Problem` where the error is found (a parser, the router, a session)
// and maps it at the boundary: over HTTP to a status and an RFC 9457
// `application/problem+json` body, over WebSocket to an `error` frame. Both
// carry the same stable `code` (the enum's snake_case name), a `title` per
// code, a `detail` sentence and, when one field is at fault, its JSON pointer
// in `field` (e.g. "/readings/faucet_1.state").
//
// The codes are part of the public API (docs/server.md): add new ones, never
// rename or renumber old ones.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace d4gr::api {

enum class errc {
  // 400: the request cannot be read at all.
  malformed_json,      // body (or WebSocket text) is not JSON
  json_too_deep,       // nesting deeper than the configured limit
  invalid_parameter,   // a query parameter (after, limit, user_id) is malformed
  // 422: JSON, but not what this endpoint accepts.
  missing_field,
  wrong_type,
  invalid_value,       // out of range, empty, not one of the allowed names
  unknown_field,       // a member this endpoint does not define (typos are refused)
  string_too_long,
  unknown_sensor,      // a reading names a sensor the session's domain does not have
  unknown_sensor_value,// ... or a value that sensor cannot take
  unknown_domain,      // create-session names a domain that is not loaded
  invalid_domain,      // PUT /v1/domains: the document does not validate
  unknown_message_type,// WebSocket: `type` is not sensor / speech / ping
  // 401 / 403
  unauthorized,        // no token, unknown token, revoked token
  forbidden,           // the token's scope does not allow this (caregiver writing, non-admin PUT)
  // 404 / 405
  not_found,           // no such route
  session_not_found,   // unknown session, or one the token may not see (never 403)
  domain_not_found,
  method_not_allowed,
  // 409
  session_ended,       // input for an ended session
  too_many_sessions,   // the user already has the configured number of open sessions
  // 413 / 431 / 429
  body_too_large,
  headers_too_large,
  rate_limited,        // events per second per session exceeded (Retry-After)
  // 5xx
  internal,
  storage_busy,        // the durable log refused the write (queue full): retry
  shutting_down,
  not_ready,           // restoring sessions after a start
  // Added with the hardening (issue 8).
  malformed_request,   // 400: the HTTP request itself cannot be parsed (request line, framing, target)
  storage_unavailable, // 503: the store cannot write now (disk full, read-only, I/O error): retry later
  too_many_connections,// 503: the server holds its connection bound (Retry-After)
  precondition_failed, // 412: reserved for conditional writes
  // Added with replicas (issue 11).
  session_moved,       // 503: another replica took this session over while the request was in flight: retry
};

// Stable code name ("unknown_sensor"), title, and HTTP status.
std::string_view code_name(errc e) noexcept;
std::string_view title(errc e) noexcept;
int http_status(errc e) noexcept;
std::optional<errc> errc_from_name(std::string_view name) noexcept;

// One problem found in a document (domain validation reports many).
struct FieldError {
  std::string field;   // JSON pointer
  std::string detail;
};

struct Problem {
  errc code = errc::internal;
  std::string detail;              // one plain sentence naming what is wrong
  std::string field;               // JSON pointer of the offending member; empty if none
  std::vector<FieldError> errors;  // all problems, when there are several
  std::optional<int> retry_after;  // seconds (429, 503)

  Problem() = default;
  Problem(errc c, std::string d, std::string f = {}) : code(c), detail(std::move(d)), field(std::move(f)) {}
  int status() const noexcept { return http_status(code); }
};

// The RFC 9457 body: {type, title, status, detail, instance, code, field?,
// errors?, retry_after?, request_id?}.
// Every string taken from the arguments (detail, field, errors, instance,
// request_id) goes through utf8_or_replaced, so the result always serialises
// with a strict dump(): a caller may pass the raw request path as `instance`.
nlohmann::json problem_json(const Problem& p, std::string_view instance, std::string_view request_id);

// The WebSocket frame: {type:"error", code, status, title, detail, field?,
// retry_after?, id? (the client's id, echoed), last_seq (the session's last
// seq, as everywhere: `seq` only ever names an event's own seq)}.
// Strings are made valid UTF-8 as in problem_json (a string id included).
nlohmann::json ws_error_json(const Problem& p, const nlohmann::json* client_id, std::int64_t last_seq);

// True when `s` is well-formed UTF-8 (no overlongs, no surrogates, nothing
// above U+10FFFF): exactly what nlohmann's strict dump() accepts.
bool is_utf8(std::string_view s) noexcept;
// `s` itself when it is well-formed UTF-8; otherwise each byte that does not
// begin a well-formed sequence becomes U+FFFD.
std::string utf8_or_replaced(std::string_view s);

// JSON pointer of an object member below `parent` ("" is the root):
// pointer_append("/readings", "a/b") == "/readings/a~1b".
std::string pointer_append(std::string_view parent, std::string_view member);
std::string pointer_append(std::string_view parent, std::size_t index);

}  // namespace d4gr::api
