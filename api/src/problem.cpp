#include "d4gr/api/problem.hpp"

#include <array>

#include <nlohmann/json.hpp>

namespace d4gr::api {

namespace {

struct Entry {
  errc code;
  std::string_view name;
  std::string_view title;
  int status;
};

constexpr std::array<Entry, 33> table{{
    {errc::malformed_json, "malformed_json", "The body is not valid JSON", 400},
    {errc::json_too_deep, "json_too_deep", "The JSON document is nested too deeply", 400},
    {errc::invalid_parameter, "invalid_parameter", "A query parameter is invalid", 400},
    {errc::missing_field, "missing_field", "A required field is missing", 422},
    {errc::wrong_type, "wrong_type", "A field has the wrong type", 422},
    {errc::invalid_value, "invalid_value", "A field has an invalid value", 422},
    {errc::unknown_field, "unknown_field", "The request has a field this endpoint does not define", 422},
    {errc::string_too_long, "string_too_long", "A string is longer than allowed", 422},
    {errc::unknown_sensor, "unknown_sensor", "The domain has no such sensor", 422},
    {errc::unknown_sensor_value, "unknown_sensor_value", "The sensor cannot take this value", 422},
    {errc::unknown_domain, "unknown_domain", "No such domain is loaded", 422},
    {errc::invalid_domain, "invalid_domain", "The domain document does not validate", 422},
    {errc::unknown_message_type, "unknown_message_type", "Unknown message type", 422},
    {errc::unauthorized, "unauthorized", "A valid bearer token is required", 401},
    {errc::forbidden, "forbidden", "The token's scope does not allow this", 403},
    {errc::not_found, "not_found", "No such resource", 404},
    {errc::session_not_found, "session_not_found", "No such session", 404},
    {errc::domain_not_found, "domain_not_found", "No such domain", 404},
    {errc::method_not_allowed, "method_not_allowed", "Method not allowed on this resource", 405},
    {errc::session_ended, "session_ended", "The session has ended", 409},
    {errc::too_many_sessions, "too_many_sessions", "The user has too many open sessions", 409},
    {errc::body_too_large, "body_too_large", "The body is larger than allowed", 413},
    {errc::headers_too_large, "headers_too_large", "The request headers are larger than allowed", 431},
    {errc::rate_limited, "rate_limited", "Too many events for this session", 429},
    {errc::internal, "internal", "Internal server error", 500},
    {errc::storage_busy, "storage_busy", "The store is busy; retry shortly", 503},
    {errc::shutting_down, "shutting_down", "The server is shutting down", 503},
    {errc::not_ready, "not_ready", "The server is not ready yet", 503},
    {errc::malformed_request, "malformed_request", "The HTTP request cannot be parsed", 400},
    {errc::storage_unavailable, "storage_unavailable", "The store cannot write now; retry later", 503},
    {errc::too_many_connections, "too_many_connections", "The server holds as many connections as it may", 503},
    {errc::precondition_failed, "precondition_failed", "A precondition of the request failed", 412},
    {errc::session_moved, "session_moved", "The session moved to another replica; retry", 503},
}};

const Entry& entry(errc e) noexcept {
  for (const auto& x : table)
    if (x.code == e) return x;
  return table[24];  // internal
}

void escape_member(std::string& out, std::string_view member) {
  for (char c : member) {
    if (c == '~') out += "~0";
    else if (c == '/') out += "~1";
    else out.push_back(c);
  }
}

// Length of the well-formed UTF-8 sequence at the start of `s`, 0 if there is
// none (Unicode 15, table 3-7: the second byte's range depends on the first).
std::size_t utf8_sequence(std::string_view s) noexcept {
  const auto b = [&](std::size_t i) { return static_cast<unsigned char>(s[i]); };
  const unsigned char c = b(0);
  if (c < 0x80) return 1;
  std::size_t n = 0;
  unsigned char lo = 0x80, hi = 0xbf;  // range of the second byte
  if (c >= 0xc2 && c <= 0xdf) n = 2;
  else if (c == 0xe0) n = 3, lo = 0xa0;
  else if (c >= 0xe1 && c <= 0xec) n = 3;
  else if (c == 0xed) n = 3, hi = 0x9f;  // no surrogates
  else if (c >= 0xee && c <= 0xef) n = 3;
  else if (c == 0xf0) n = 4, lo = 0x90;
  else if (c >= 0xf1 && c <= 0xf3) n = 4;
  else if (c == 0xf4) n = 4, hi = 0x8f;  // <= U+10FFFF
  else return 0;
  if (s.size() < n || b(1) < lo || b(1) > hi) return 0;
  for (std::size_t i = 2; i < n; ++i)
    if ((b(i) & 0xc0) != 0x80) return 0;
  return n;
}

nlohmann::json errors_json(const std::vector<FieldError>& errors) {
  auto arr = nlohmann::json::array();
  for (const auto& e : errors) arr.push_back({{"field", utf8_or_replaced(e.field)}, {"detail", utf8_or_replaced(e.detail)}});
  return arr;
}

}  // namespace

bool is_utf8(std::string_view s) noexcept {
  for (std::size_t i = 0; i < s.size();) {
    const auto n = utf8_sequence(s.substr(i));
    if (n == 0) return false;
    i += n;
  }
  return true;
}

std::string utf8_or_replaced(std::string_view s) {
  if (is_utf8(s)) return std::string(s);
  std::string out;
  out.reserve(s.size() + 8);
  for (std::size_t i = 0; i < s.size();) {
    const auto n = utf8_sequence(s.substr(i));
    if (n == 0) {
      out += "\xEF\xBF\xBD";  // U+FFFD
      ++i;
    } else {
      out.append(s.substr(i, n));
      i += n;
    }
  }
  return out;
}

std::string_view code_name(errc e) noexcept { return entry(e).name; }
std::string_view title(errc e) noexcept { return entry(e).title; }
int http_status(errc e) noexcept { return entry(e).status; }

std::optional<errc> errc_from_name(std::string_view name) noexcept {
  for (const auto& x : table)
    if (x.name == name) return x.code;
  return std::nullopt;
}

std::string pointer_append(std::string_view parent, std::string_view member) {
  std::string out(parent);
  out.push_back('/');
  escape_member(out, member);
  return out;
}

std::string pointer_append(std::string_view parent, std::size_t index) {
  std::string out(parent);
  out.push_back('/');
  out += std::to_string(index);
  return out;
}

nlohmann::json problem_json(const Problem& p, std::string_view instance, std::string_view request_id) {
  nlohmann::json j;
  j["type"] = "urn:d4gr:problem:" + std::string(code_name(p.code));
  j["title"] = title(p.code);
  j["status"] = p.status();
  j["detail"] = p.detail.empty() ? std::string(title(p.code)) : utf8_or_replaced(p.detail);
  j["code"] = code_name(p.code);
  if (!instance.empty()) j["instance"] = utf8_or_replaced(instance);
  if (!p.field.empty()) j["field"] = utf8_or_replaced(p.field);
  if (!p.errors.empty()) j["errors"] = errors_json(p.errors);
  if (p.retry_after) j["retry_after"] = *p.retry_after;
  if (!request_id.empty()) j["request_id"] = utf8_or_replaced(request_id);
  return j;
}

nlohmann::json ws_error_json(const Problem& p, const nlohmann::json* client_id, std::int64_t last_seq) {
  nlohmann::json j;
  j["type"] = "error";
  if (client_id && client_id->is_string()) j["id"] = utf8_or_replaced(client_id->get_ref<const std::string&>());
  else if (client_id && !client_id->is_null()) j["id"] = *client_id;
  j["last_seq"] = last_seq;
  j["code"] = code_name(p.code);
  j["status"] = p.status();
  j["title"] = title(p.code);
  j["detail"] = p.detail.empty() ? std::string(title(p.code)) : utf8_or_replaced(p.detail);
  if (!p.field.empty()) j["field"] = utf8_or_replaced(p.field);
  if (!p.errors.empty()) j["errors"] = errors_json(p.errors);
  if (p.retry_after) j["retry_after"] = *p.retry_after;
  return j;
}

}  // namespace d4gr::api
