// d4gr/api/rules.hpp — the validation rules shared by the server, the api
// parsers and the CLIs.
//
// Why one header: the same rule used to be written in several places and the
// copies disagreed (the token endpoint accepted user ids that sessions refuse;
// the PUT route refused "wang2017-kitchen", a name the domain loader accepts).
// Every check of a user id, a domain name or a sensor reliability calls these.
// Pure functions, no allocation, no I/O.
#pragma once

#include <cstddef>
#include <string_view>

namespace d4gr::api {

// A user id: 1..kMaxUserIdLength bytes, each an ASCII letter, digit or one of
// `_ - . @ :` (so an id is safe in a URL, a log line and a metrics label).
inline constexpr std::size_t kMaxUserIdLength = 128;
inline constexpr std::string_view kUserIdRule = "1 to 128 characters of letters, digits and _ - . @ :";
bool valid_user_id(std::string_view s) noexcept;

// A domain name (the document's `name`, the `{name}` of PUT /v1/domains, a
// file name under the domains directory): 1..kMaxDomainNameLength bytes of
// `a-z 0-9 _ -`, starting with a letter or a digit ("wang2017-kitchen").
inline constexpr std::size_t kMaxDomainNameLength = 64;
inline constexpr std::string_view kDomainNameRule =
    "1 to 64 characters of a-z, 0-9, _ and -, starting with a letter or a digit";
bool valid_domain_name(std::string_view s) noexcept;

// The sensor reliability a session may ask for: [kMinSensorReliability,
// kMaxSensorReliability]. NaN is not valid. (A domain's default_reliability
// is checked by the engine as (0.5, 1]: 0.5 is allowed per session only.)
inline constexpr double kMinSensorReliability = 0.5;
inline constexpr double kMaxSensorReliability = 1.0;
inline constexpr std::string_view kSensorReliabilityRule = "[0.5, 1]";
constexpr bool valid_sensor_reliability(double r) noexcept {
  return r >= kMinSensorReliability && r <= kMaxSensorReliability;  // false for NaN
}

// Token label (POST /v1/tokens `label`): at most this many bytes.
inline constexpr std::size_t kMaxTokenLabelLength = 256;

}  // namespace d4gr::api
