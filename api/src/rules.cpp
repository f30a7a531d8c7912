#include "d4gr/api/rules.hpp"

#include <algorithm>

namespace d4gr::api {

namespace {

constexpr bool ascii_lower_or_digit(char c) noexcept { return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9'); }

}  // namespace

bool valid_user_id(std::string_view s) noexcept {
  if (s.empty() || s.size() > kMaxUserIdLength) return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return ascii_lower_or_digit(c) || (c >= 'A' && c <= 'Z') || c == '_' || c == '-' || c == '.' || c == '@' ||
           c == ':';
  });
}

bool valid_domain_name(std::string_view s) noexcept {
  if (s.empty() || s.size() > kMaxDomainNameLength || !ascii_lower_or_digit(s.front())) return false;
  return std::all_of(s.begin(), s.end(), [](char c) { return ascii_lower_or_digit(c) || c == '_' || c == '-'; });
}

}  // namespace d4gr::api
