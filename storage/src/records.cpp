#include "d4gr/storage/records.hpp"

namespace d4gr::storage {

std::string_view to_string(SessionStatus status) noexcept {
  return status == SessionStatus::open ? "open" : "ended";
}

std::optional<SessionStatus> parse_session_status(std::string_view text) noexcept {
  if (text == "open") return SessionStatus::open;
  if (text == "ended") return SessionStatus::ended;
  return std::nullopt;
}

std::string_view to_string(TokenScope scope) noexcept {
  switch (scope) {
    case TokenScope::admin: return "admin";
    case TokenScope::device: return "device";
    case TokenScope::caregiver: return "caregiver";
  }
  return "device";
}

std::optional<TokenScope> parse_token_scope(std::string_view text) noexcept {
  if (text == "admin") return TokenScope::admin;
  if (text == "device") return TokenScope::device;
  if (text == "caregiver") return TokenScope::caregiver;
  return std::nullopt;
}

}  // namespace d4gr::storage
