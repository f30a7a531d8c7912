// The request target as it came off the wire, decoded once and strictly, and
// the one way a path becomes a file under the web root.
//
// Why this file exists: the router and the static handler used to see a path
// that was percent-decoded as a whole, so "%2F" became a separator after the
// fact and "//etc/passwd" became an absolute path. Here the raw path is split
// on '/' first and each segment is decoded on its own: a decoded '/' stays
// inside its segment and can never route or traverse. Anything that is not a
// well-formed origin-form target (bad escapes, control bytes, NUL, invalid
// UTF-8, duplicate query keys) is refused as a whole, so handlers only ever see
// clean text. No Beast, no I/O but the filesystem checks of resolve_static.
#pragma once

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace d4gr::server {

struct RequestTarget {
  std::string path;                   // the raw path as sent (no query), for messages and logs
  std::vector<std::string> segments;  // "/a/b%2Fc/" -> {"a", "b/c"}; "/" -> {}; "//x" -> {"", "x"}
  std::map<std::string, std::string> query;
};

// True when `s` is well-formed UTF-8 (no overlongs, no surrogates, <= U+10FFFF).
bool valid_utf8(std::string_view s) noexcept;

// Parses an origin-form request target ("/path?query"). The error is one
// sentence for a 400 problem body; it never echoes the offending bytes.
std::variant<RequestTarget, std::string> parse_target(std::string_view target);

// The regular file that `segments` name below `canonical_root` (which must be
// the canonical path of an existing directory, computed once at start), or
// nullopt. Refuses empty, ".", ".." and dot-file segments, segments holding
// '/', '\\' or NUL, and anything whose canonical path (links resolved) leaves
// the root. No segments, or a directory, means its index.html.
std::optional<std::filesystem::path> resolve_static(const std::filesystem::path& canonical_root,
                                                    const std::vector<std::string>& segments);

}  // namespace d4gr::server
