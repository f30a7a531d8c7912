#include "request_target.hpp"

#include <cstdint>
#include <system_error>

namespace d4gr::server {

namespace {

int hex_value(char c) noexcept {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// Bytes that may appear literally in a target: printable ASCII but space,
// '#' (a fragment never reaches a server) and the bytes RFC 3986 excludes.
bool allowed_raw(unsigned char c) noexcept {
  if (c <= 0x20 || c >= 0x7f) return false;
  switch (c) {
    case '"': case '#': case '<': case '>': case '\\': case '^': case '`': case '{': case '|': case '}':
      return false;
    default:
      return true;
  }
}

// Decodes one segment or query component. nullopt on a malformed escape or a
// decoded control byte; the caller checks UTF-8 on the whole.
std::optional<std::string> decode(std::string_view s, bool plus_is_space) {
  std::string out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    if (c == '%') {
      if (i + 2 >= s.size()) return std::nullopt;
      const int h = hex_value(s[i + 1]), l = hex_value(s[i + 2]);
      if (h < 0 || l < 0) return std::nullopt;
      const auto byte = static_cast<unsigned char>(h * 16 + l);
      if (byte < 0x20 || byte == 0x7f) return std::nullopt;  // NUL, CR, LF, other controls
      out.push_back(static_cast<char>(byte));
      i += 2;
    } else {
      out.push_back(plus_is_space && c == '+' ? ' ' : c);
    }
  }
  return out;
}

}  // namespace

bool valid_utf8(std::string_view s) noexcept {
  std::size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x80) {
      ++i;
      continue;
    }
    std::size_t n;
    std::uint32_t cp;
    if (c >= 0xc2 && c <= 0xdf) n = 1, cp = c & 0x1f;
    else if (c >= 0xe0 && c <= 0xef) n = 2, cp = c & 0x0f;
    else if (c >= 0xf0 && c <= 0xf4) n = 3, cp = c & 0x07;
    else return false;  // continuation byte first, overlong lead (c0, c1), or > f4
    if (i + n >= s.size()) return false;
    for (std::size_t k = 1; k <= n; ++k) {
      const auto d = static_cast<unsigned char>(s[i + k]);
      if ((d & 0xc0) != 0x80) return false;
      cp = (cp << 6) | (d & 0x3f);
    }
    if ((n == 2 && cp < 0x800) || (n == 3 && cp < 0x10000) || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff))
      return false;
    i += n + 1;
  }
  return true;
}

std::variant<RequestTarget, std::string> parse_target(std::string_view target) {
  if (target.empty() || target.front() != '/') return std::string("the request target must be a path starting with /");
  for (char c : target)
    if (!allowed_raw(static_cast<unsigned char>(c)))
      return std::string("the request target holds a byte that must be percent-encoded");
  RequestTarget out;
  const auto q = target.find('?');
  const std::string_view path = target.substr(0, q);
  out.path = std::string(path);
  // Split first, then decode each segment: "%2F" never becomes a separator.
  std::string_view rest = path.substr(1);
  if (!rest.empty()) {
    while (true) {
      const auto slash = rest.find('/');
      auto seg = decode(rest.substr(0, slash), false);
      if (!seg || !valid_utf8(*seg))
        return std::string("a path segment has a malformed percent-escape, a control byte or invalid UTF-8");
      out.segments.push_back(std::move(*seg));
      if (slash == std::string_view::npos) break;
      rest = rest.substr(slash + 1);
    }
    if (out.segments.back().empty()) out.segments.pop_back();  // one trailing slash is the same resource
  }
  if (q != std::string_view::npos) {
    std::string_view query = target.substr(q + 1);
    while (!query.empty()) {
      const auto amp = query.find('&');
      const std::string_view kv = query.substr(0, amp);
      const auto eq = kv.find('=');
      auto k = decode(kv.substr(0, eq), true);
      auto v = eq == std::string_view::npos ? std::optional<std::string>(std::string()) : decode(kv.substr(eq + 1), true);
      if (!k || !v || !valid_utf8(*k) || !valid_utf8(*v))
        return std::string("a query parameter has a malformed percent-escape, a control byte or invalid UTF-8");
      if (!k->empty() && !out.query.emplace(std::move(*k), std::move(*v)).second)
        return std::string("a query parameter is given more than once");
      if (amp == std::string_view::npos) break;
      query = query.substr(amp + 1);
    }
  }
  return out;
}

std::optional<std::filesystem::path> resolve_static(const std::filesystem::path& canonical_root,
                                                    const std::vector<std::string>& segments) {
  namespace fs = std::filesystem;
  fs::path p = canonical_root;
  for (const auto& s : segments) {
    if (s.empty() || s.front() == '.') return std::nullopt;  // "", ".", "..", dot-files
    if (s.find_first_of(std::string_view("/\\\0", 3)) != std::string::npos) return std::nullopt;
    p /= s;
  }
  std::error_code ec;
  if (fs::is_directory(p, ec)) p /= "index.html";
  const fs::path real = fs::canonical(p, ec);  // resolves every link
  if (ec) return std::nullopt;
  // Inside the root after resolving: the root's components are a prefix.
  auto r = canonical_root.begin();
  auto x = real.begin();
  for (; r != canonical_root.end(); ++r, ++x)
    if (x == real.end() || *x != *r) return std::nullopt;
  if (!fs::is_regular_file(real, ec) || ec) return std::nullopt;
  return real;
}

}  // namespace d4gr::server
