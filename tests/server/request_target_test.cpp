// server/src/request_target.{hpp,cpp} on its own (no Beast, no server): how a
// raw request target becomes segments and query parameters, and how segments
// become a file under the web root. Each case is an attack from issue 8 or
// one of its encodings.
#include "request_target.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace d4gr::server {
namespace {

namespace fs = std::filesystem;
using Segments = std::vector<std::string>;

RequestTarget parsed(std::string_view target) {
  auto r = parse_target(target);
  if (auto* err = std::get_if<std::string>(&r)) {
    ADD_FAILURE() << "refused " << target << ": " << *err;
    return {};
  }
  return std::get<RequestTarget>(r);
}

// The error of a target that must be refused; it must not echo the target.
std::string refused(std::string_view target) {
  auto r = parse_target(target);
  if (!std::holds_alternative<std::string>(r)) {
    ADD_FAILURE() << "accepted " << target;
    return {};
  }
  const auto& err = std::get<std::string>(r);
  EXPECT_FALSE(err.empty());
  EXPECT_TRUE(valid_utf8(err));
  if (target.size() > 4) {  // long enough not to occur in the sentence by chance
    EXPECT_EQ(err.find(target.substr(1)), std::string::npos) << err;
  }
  return err;
}

// ---- parse_target ----

TEST(ParseTarget, SplitsThenDecodesEachSegment) {
  EXPECT_EQ(parsed("/").segments, Segments{});
  EXPECT_EQ(parsed("/index.html").segments, Segments{"index.html"});
  EXPECT_EQ(parsed("/a/b/").segments, (Segments{"a", "b"}));  // one trailing slash: the same resource
  EXPECT_EQ(parsed("/a%20b/c+d").segments, (Segments{"a b", "c+d"}));  // '+' is a space only in a query
  EXPECT_EQ(parsed("/caf%C3%A9").segments, Segments{"caf\xc3\xa9"});
  EXPECT_EQ(parsed("/v1/sessions?x=1").path, "/v1/sessions");
}

TEST(ParseTarget, EncodedSlashStaysInsideItsSegment) {
  // /v1/sessions/SID%2Fbelief must not route to /v1/sessions/SID/belief.
  EXPECT_EQ(parsed("/v1/sessions/SID%2Fbelief").segments, (Segments{"v1", "sessions", "SID/belief"}));
  EXPECT_EQ(parsed("/v1/sessions/SID%2fbelief").segments, (Segments{"v1", "sessions", "SID/belief"}));
  EXPECT_EQ(parsed("/%2Fetc%2Fpasswd").segments, Segments{"/etc/passwd"});
  EXPECT_EQ(parsed("/..%2f..").segments, Segments{"../.."});
}

TEST(ParseTarget, DoubledSlashesAndDotSegmentsAreKeptForTheResolverToRefuse) {
  EXPECT_EQ(parsed("//etc/passwd").segments, (Segments{"", "etc", "passwd"}));
  EXPECT_EQ(parsed("//proc/self/cwd/data/admin-token").segments.front(), "");
  EXPECT_EQ(parsed("/%2e%2e/").segments, Segments{".."});
  EXPECT_EQ(parsed("/%2E/x").segments, (Segments{".", "x"}));
  EXPECT_EQ(parsed("/a//").segments, (Segments{"a", ""}));
}

TEST(ParseTarget, RefusesNulControlBytesAndBadEscapes) {
  refused("/a%00b");
  refused("/a%0Ab");  // LF: a header injection in a log line or a redirect
  refused("/a%0db");
  refused("/a%7f");
  refused("/x?k=%00");
  refused("/a%");
  refused("/a%4");
  refused("/a%zz");
  refused("/a%%41");
}

TEST(ParseTarget, RefusesRawBytesThatMustBeEncoded) {
  refused("/a\\b");
  refused("/a b");
  refused(std::string_view("/a\0b", 4));
  refused("/a\"b");
  refused("/a#frag");
  refused("/caf\xc3\xa9");  // raw UTF-8 must be percent-encoded
  refused("/a\x7f");
  refused("");
  refused("etc/passwd");
  refused("http://host/");  // absolute-form is not origin-form
  refused("*");
  // An encoded backslash decodes (it is text), and the resolver refuses it.
  EXPECT_EQ(parsed("/a%5Cb").segments, Segments{"a\\b"});
}

TEST(ParseTarget, RefusesInvalidUtf8AfterDecoding) {
  refused("/%ff");
  refused("/%c0%af");        // overlong '/'
  refused("/%e0%80%af");     // overlong '/', three bytes
  refused("/%ed%a0%80");     // a surrogate
  refused("/%f4%90%80%80");  // above U+10FFFF
  refused("/%e2%82");        // truncated
  refused("/x?name=%ff");
  refused("/x?%c0%af=1");
  EXPECT_EQ(parsed("/%e2%82%ac").segments, Segments{"\xe2\x82\xac"});
}

TEST(ParseTarget, QueryParameters) {
  const auto t = parsed("/v1/sessions?user_id=alice&status=open&q=a+b%20c%26d&flag&=ignored&");
  EXPECT_EQ(t.query.at("user_id"), "alice");
  EXPECT_EQ(t.query.at("status"), "open");
  EXPECT_EQ(t.query.at("q"), "a b c&d");
  EXPECT_EQ(t.query.at("flag"), "");
  EXPECT_EQ(t.query.size(), 4u);
  EXPECT_TRUE(parsed("/a?").query.empty());
  EXPECT_EQ(parsed("/a?x=1?2").query.at("x"), "1?2");
}

TEST(ParseTarget, DuplicateQueryKeysAreRefused) {
  refused("/v1/sessions/x/history?after=0&after=9");
  refused("/x?a=1&b=2&a=1");
  refused("/x?a&a");
  refused("/x?a=1&%61=2");  // the same key, once encoded
}

// ---- resolve_static ----

class StaticRoot : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "d4gr-request-target-XXXXXX").string();
    ASSERT_NE(mkdtemp(tmpl.data()), nullptr);
    base_ = fs::canonical(tmpl);
    const fs::path r = base_ / "web";
    fs::create_directories(r / "assets" / "sub");
    fs::create_directories(r / "empty");
    write(r / "index.html", "page");
    write(r / "assets" / "app.js", "js");
    write(r / "assets" / "sub" / "index.html", "sub page");
    write(r / ".secret", "dot-file");
    fs::create_directories(r / ".git");
    write(r / ".git" / "config", "dot-dir");
    write(base_ / "secret.txt", "outside");
    fs::create_symlink(base_ / "secret.txt", r / "escape.txt");   // absolute link out
    fs::create_symlink("../secret.txt", r / "relative-escape");  // relative link out
    fs::create_directory_symlink("/etc", r / "etc");             // directory link out
    fs::create_directory_symlink(base_, r / "up");
    fs::create_symlink("assets/app.js", r / "alias.js");         // link to a file inside
    fs::create_directory_symlink("assets", r / "static");        // link to a directory inside
    fs::create_symlink("loop", r / "loop");                      // a link to itself
    root_ = fs::canonical(r);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(base_, ec);
  }
  static void write(const fs::path& p, const char* text) { std::ofstream(p) << text; }
  std::optional<fs::path> resolve(std::string_view target) { return resolve_static(root_, parsed(target).segments); }

  fs::path base_, root_;
};

TEST_F(StaticRoot, ServesFilesAndIndexPages) {
  EXPECT_EQ(resolve("/"), root_ / "index.html");
  EXPECT_EQ(resolve("/index.html"), root_ / "index.html");
  EXPECT_EQ(resolve("/assets/app.js"), root_ / "assets" / "app.js");
  EXPECT_EQ(resolve("/assets/sub"), root_ / "assets" / "sub" / "index.html");
  EXPECT_EQ(resolve("/assets/sub/"), root_ / "assets" / "sub" / "index.html");
  EXPECT_EQ(resolve("/empty"), std::nullopt);  // a directory without index.html
  EXPECT_EQ(resolve("/assets"), std::nullopt);
  EXPECT_EQ(resolve("/missing.js"), std::nullopt);
}

TEST_F(StaticRoot, AbsolutePathsNeverEscape) {
  EXPECT_EQ(resolve("//etc/passwd"), std::nullopt);
  EXPECT_EQ(resolve("//proc/self/cwd/data/admin-token"), std::nullopt);
  EXPECT_EQ(resolve("/%2Fetc%2Fpasswd"), std::nullopt);
  EXPECT_EQ(resolve_static(root_, {"/etc/passwd"}), std::nullopt);
  EXPECT_EQ(resolve_static(root_, {"", "etc", "passwd"}), std::nullopt);
}

TEST_F(StaticRoot, DotSegmentsAndTraversalAreRefused) {
  EXPECT_EQ(resolve("/..%2f..%2fsecret.txt"), std::nullopt);
  EXPECT_EQ(resolve("/%2e%2e/secret.txt"), std::nullopt);
  EXPECT_EQ(resolve("/assets/%2e%2e/index.html"), std::nullopt);
  EXPECT_EQ(resolve("/./index.html"), std::nullopt);
  EXPECT_EQ(resolve_static(root_, {"..", "secret.txt"}), std::nullopt);
  EXPECT_EQ(resolve_static(root_, {"assets", "..", "..", "secret.txt"}), std::nullopt);
  EXPECT_EQ(resolve_static(root_, {"."}), std::nullopt);
}

TEST_F(StaticRoot, DotFilesAreRefused) {
  EXPECT_EQ(resolve("/.secret"), std::nullopt);
  EXPECT_EQ(resolve("/.git/config"), std::nullopt);
  EXPECT_EQ(resolve("/%2esecret"), std::nullopt);
}

TEST_F(StaticRoot, BackslashAndNulSegmentsAreRefused) {
  EXPECT_EQ(resolve("/assets%5Capp.js"), std::nullopt);
  EXPECT_EQ(resolve_static(root_, {"assets\\app.js"}), std::nullopt);
  EXPECT_EQ(resolve_static(root_, {"..\\secret.txt"}), std::nullopt);
  EXPECT_EQ(resolve_static(root_, {std::string("index.html\0.png", 15)}), std::nullopt);
  EXPECT_EQ(resolve_static(root_, {"assets/app.js"}), std::nullopt);  // '/' inside a segment
}

TEST_F(StaticRoot, SymlinksOutOfTheRootAreRefused) {
  EXPECT_EQ(resolve("/escape.txt"), std::nullopt);
  EXPECT_EQ(resolve("/relative-escape"), std::nullopt);
  EXPECT_EQ(resolve("/etc/passwd"), std::nullopt);
  EXPECT_EQ(resolve("/up/secret.txt"), std::nullopt);
  EXPECT_EQ(resolve("/up/web/index.html"), root_ / "index.html");  // out and back in: the real file is inside
  EXPECT_EQ(resolve("/loop"), std::nullopt);
}

TEST_F(StaticRoot, SymlinksInsideTheRootAreFollowed) {
  EXPECT_EQ(resolve("/alias.js"), root_ / "assets" / "app.js");
  EXPECT_EQ(resolve("/static/app.js"), root_ / "assets" / "app.js");
  EXPECT_EQ(resolve("/static/sub/"), root_ / "assets" / "sub" / "index.html");
}

TEST_F(StaticRoot, ARootPrefixIsNotTheRoot) {
  // "/base/web-other" starts with the string "/base/web" but is not inside it.
  fs::create_directories(base_ / "web-other");
  write(base_ / "web-other" / "x.txt", "sibling");
  fs::create_symlink(base_ / "web-other" / "x.txt", root_ / "sibling.txt");
  EXPECT_EQ(resolve("/sibling.txt"), std::nullopt);
}

// ---- valid_utf8 ----

TEST(ValidUtf8, AcceptsWellFormedAndRefusesTheRest) {
  EXPECT_TRUE(valid_utf8(""));
  EXPECT_TRUE(valid_utf8("ascii"));
  EXPECT_TRUE(valid_utf8("\xc2\x80\xdf\xbf\xe0\xa0\x80\xed\x9f\xbf\xee\x80\x80\xf0\x90\x80\x80\xf4\x8f\xbf\xbf"));
  for (std::string bad : {"\x80", "\xbf", "\xc0\x80", "\xc1\xbf", "\xe0\x80\x80", "\xe0\x9f\xbf", "\xed\xa0\x80",
                          "\xed\xbf\xbf", "\xf0\x80\x80\x80", "\xf0\x8f\xbf\xbf", "\xf4\x90\x80\x80", "\xf5\x80\x80\x80",
                          "\xff", "\xc2", "\xe2\x82", "\xf0\x90\x80", "\xc2\x41", "\xe2\x28\xa1"})
    EXPECT_FALSE(valid_utf8(bad)) << testing::PrintToString(bad);
}

}  // namespace
}  // namespace d4gr::server
