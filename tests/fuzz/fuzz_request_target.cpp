// The request target decoding and the static-file resolution
// (server/src/request_target.{hpp,cpp}) against a temporary web root that
// holds files, a directory, a dot-file, and symlinks pointing inside and
// outside it.
//
// Two inputs per run: the bytes as a request target (parse_target, then
// resolve_static on its segments), and the bytes split on '/' as raw
// segments (resolve_static's own defences, whatever the parser let through).
// Invariants: parse_target's segments and query are UTF-8 without control
// bytes; valid_utf8 agrees with api::is_utf8 (nlohmann's rule); every path
// resolve_static returns is a regular file inside the root, canonical.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>
#include <vector>

#include "common.hpp"
#include "request_target.hpp"

namespace {

namespace fs = std::filesystem;
using d4gr::fuzz::check;

fs::path g_base;  // temp dir: root/ plus a file outside it
fs::path g_root;  // canonical web root

void write(const fs::path& p, const char* text) { std::ofstream(p) << text; }

void make_root() {
  std::string tmpl = (fs::temp_directory_path() / "d4gr-fuzz-root-XXXXXX").string();
  if (!mkdtemp(tmpl.data())) d4gr::fuzz::fail("mkdtemp");
  g_base = fs::canonical(tmpl);
  const fs::path root = g_base / "root";
  fs::create_directories(root / "assets" / "sub");
  write(root / "index.html", "<!doctype html>");
  write(root / "assets" / "app.js", "1");
  write(root / "assets" / "sub" / "index.html", "sub");
  write(root / ".secret", "dot-file");
  write(g_base / "outside.txt", "outside the root");
  fs::create_symlink(root / "assets" / "app.js", root / "inside-link.js");  // allowed: inside
  fs::create_symlink(g_base / "outside.txt", root / "outside-link");        // refused
  fs::create_symlink("/etc", root / "etc");                                  // refused
  fs::create_directory_symlink(g_base, root / "up");                         // refused
  fs::create_symlink("..", root / "assets" / "dotdot");                      // to the root: its index.html
  g_root = fs::canonical(root);
  std::atexit([] {
    std::error_code ec;
    fs::remove_all(g_base, ec);
  });
}

bool inside_root(const fs::path& p) {
  auto r = g_root.begin();
  auto x = p.begin();
  for (; r != g_root.end(); ++r, ++x)
    if (x == p.end() || *x != *r) return false;
  return x != p.end();  // strictly below the root
}

void check_resolved(const std::vector<std::string>& segments) {
  const auto got = d4gr::server::resolve_static(g_root, segments);
  if (!got) return;
  check(got->is_absolute(), "resolve_static returned a relative path", got->string());
  check(inside_root(*got), "resolve_static left the web root", got->string());
  std::error_code ec;
  check(fs::is_regular_file(*got, ec), "resolve_static returned a non-file", got->string());
  check(fs::canonical(*got, ec) == *got, "resolve_static returned a non-canonical path", got->string());
  check(got->string().find(g_base.string() + "/outside") != 0, "resolved to the file outside", got->string());
}

bool control(unsigned char c) { return c < 0x20 || c == 0x7f; }

void check_clean(const std::string& s, const char* what) {
  check(d4gr::api::is_utf8(s), what, "invalid UTF-8");
  for (unsigned char c : s) check(!control(c), what, "control byte or NUL");
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  make_root();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view in(reinterpret_cast<const char*>(data), size);
  // The two UTF-8 validators must agree (the server's and nlohmann's rule).
  check(d4gr::server::valid_utf8(in) == d4gr::api::is_utf8(in), "valid_utf8 disagrees with api::is_utf8");

  const auto parsed = d4gr::server::parse_target(in);
  if (const auto* err = std::get_if<std::string>(&parsed)) {
    check(!err->empty(), "empty parse_target error");
    check(err->find_first_of(std::string_view("\0", 1)) == std::string::npos && d4gr::api::is_utf8(*err),
          "parse_target error is not clean text");
    check(err->size() < 200, "parse_target error echoes the input");  // a fixed sentence
  } else {
    const auto& t = std::get<d4gr::server::RequestTarget>(parsed);
    check(!in.empty() && in.front() == '/', "accepted a target without a leading /");
    check(in.substr(0, t.path.size()) == t.path, "path is not the raw prefix of the target");
    check(t.path.find('?') == std::string::npos, "path holds the query");
    for (const auto& s : t.segments) check_clean(s, "segment");
    for (const auto& [k, v] : t.query) {
      check(!k.empty(), "empty query key");
      check_clean(k, "query key");
      check_clean(v, "query value");
    }
    // A decoded '/' stays in its segment: never more segments than raw slashes.
    std::size_t slashes = 0;
    for (char c : t.path) slashes += c == '/';
    check(t.segments.size() <= slashes, "more segments than slashes");
    check_resolved(t.segments);
  }

  // Raw segments: whatever bytes, resolve_static must stay inside the root.
  std::vector<std::string> raw;
  std::string_view rest = in;
  while (raw.size() < 16) {
    const auto slash = rest.find('/');
    raw.emplace_back(rest.substr(0, slash));
    if (slash == std::string_view::npos) break;
    rest.remove_prefix(slash + 1);
  }
  check_resolved(raw);
  return 0;
}
