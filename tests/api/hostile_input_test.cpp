// Hostile request bodies and WebSocket texts (issue 8): every input gets a
// Problem, never an exception, and every Problem serialises with a strict
// dump() — the detail never quotes the bytes that made the input invalid.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "d4gr/api/domain_json.hpp"
#include "d4gr/api/messages.hpp"

namespace d4gr::api {
namespace {

using nlohmann::json;

// The Problem of a text parse_document must refuse; fails the test when it
// throws or accepts.
Problem refused(std::string_view text) {
  std::optional<Result<json>> r;
  EXPECT_NO_THROW(r.emplace(parse_document(text, JsonLimits{}))) << text;
  if (!r) return {};
  EXPECT_FALSE(r->ok()) << "accepted: " << text;
  return r->ok() ? Problem{} : r->problem();
}

// Both wire forms of `p` dump strictly (the default error_handler throws on
// invalid UTF-8) and say the same detail.
void expect_serialisable(const Problem& p, std::string_view instance = "/v1/sessions") {
  std::string http, ws;
  EXPECT_NO_THROW(http = problem_json(p, instance, "req-1").dump()) << p.detail;
  const json id = "c1";
  EXPECT_NO_THROW(ws = ws_error_json(p, &id, 3).dump()) << p.detail;
  EXPECT_TRUE(is_utf8(http));
  EXPECT_TRUE(is_utf8(ws));
}

TEST(HostileInput, NumbersOutOfRangeAreMalformedJson) {
  for (const std::string& text : std::vector<std::string>{"[-1e999]", "{\"type\":\"ping\",\"id\":1e400}", "1e309", "{\"time\":-1E+400}",
                           "[1" + std::string(400, '0') + "]"}) {
    const Problem p = refused(text);
    EXPECT_EQ(code_name(p.code), "malformed_json") << text;
    EXPECT_EQ(p.status(), 400);
    EXPECT_EQ(p.detail, "a number is out of range") << text;
    expect_serialisable(p);
  }
  // Tiny numbers underflow to 0 and are ordinary JSON.
  EXPECT_TRUE(parse_document("[1e-400]", JsonLimits{}).ok());
}

TEST(HostileInput, InvalidUtf8IsMalformedJsonWithoutTheBytes) {
  const std::vector<std::string> texts{"{\"text\":\"\xff\"}", "{\"text\":\"a\xc0\xaf\"}", "{\"\xfe\":1}",
                                       "{\"text\":\"\xed\xa0\x80\"}",  // a surrogate, encoded
                                       "[\"\xf4\x90\x80\x80\"]",       // above U+10FFFF
                                       "\xff", "{\"text\":\"ok\"}\xff"};
  for (const auto& text : texts) {
    const Problem p = refused(text);
    EXPECT_EQ(code_name(p.code), "malformed_json") << p.detail;
    EXPECT_TRUE(is_utf8(p.detail)) << p.detail;
    for (char c : p.detail) EXPECT_LT(static_cast<unsigned char>(c), 0x80) << p.detail;
    expect_serialisable(p);
  }
}

TEST(HostileInput, MalformedTextIsDescribedWithoutQuotingIt) {
  // "last read" would echo the secret-looking token; the position is enough.
  const Problem p = refused("{\"a\": tru3_SECRET}");
  EXPECT_EQ(code_name(p.code), "malformed_json");
  EXPECT_NE(p.detail.find("line 1"), std::string::npos) << p.detail;
  EXPECT_EQ(p.detail.find("SECRET"), std::string::npos) << p.detail;
  EXPECT_EQ(p.detail.find("tru3"), std::string::npos) << p.detail;
  expect_serialisable(p);
  // Lone surrogate escapes are refused by the parser, described the same way.
  const Problem s = refused(R"({"text":"\ud800"})");
  EXPECT_EQ(code_name(s.code), "malformed_json");
  expect_serialisable(s);
  expect_serialisable(refused(""));
  expect_serialisable(refused("{\"a\":1,"));
}

TEST(HostileInput, ParsedStringsStayValidInEveryDetail) {
  // Valid UTF-8 and escapes are accepted; the details that quote them serialise.
  auto doc = parse_document(R"({"type":"sensor","id":"\u00e9\u0000","readings":{"caf\u00e9\u0000":"x"}})", JsonLimits{});
  ASSERT_TRUE(doc.ok()) << doc.problem().detail;
  auto env = parse_envelope(*doc, JsonLimits{});
  ASSERT_TRUE(env.ok());
  auto speech = parse_speech(*doc, JsonLimits{});
  ASSERT_FALSE(speech.ok());
  expect_serialisable(speech.problem());
  auto token = parse_create_token(*doc, JsonLimits{});
  ASSERT_FALSE(token.ok());
  expect_serialisable(token.problem());
  auto bad_type = parse_envelope(json{{"type", "sens\xc3\xa9or\u0001"}}, JsonLimits{});
  ASSERT_FALSE(bad_type.ok());
  expect_serialisable(bad_type.problem());
}

TEST(HostileInput, DomainAndScenarioTextsAreTotal) {
  for (std::string text : {"{\"format\":\"d4gr-domain\",\"version\":1e400}", "[-1e999]", "{\"name\":\"\xff\"}"}) {
    DomainLoad r = std::shared_ptr<const Domain>();
    ASSERT_NO_THROW(r = parse_domain(text)) << text;
    ASSERT_TRUE(std::holds_alternative<LoadError>(r));
    const auto& problems = std::get<LoadError>(r).problems;
    ASSERT_EQ(problems.size(), 1u);
    EXPECT_NE(problems[0].message.find("malformed JSON"), std::string::npos);
    EXPECT_TRUE(is_utf8(problems[0].message)) << problems[0].message;
  }
  auto kitchen = load_domain_file(std::string(D4GR_SOURCE_DIR) + "/domains/kitchen.json");
  ASSERT_TRUE(std::holds_alternative<std::shared_ptr<const Domain>>(kitchen));
  const auto& d = *std::get<std::shared_ptr<const Domain>>(kitchen);
  ScenarioLoad s = LoadError{};
  ASSERT_NO_THROW(s = parse_scenario("{\"format\":\"d4gr-scenario\",\"case\":1e400}", d));
  EXPECT_TRUE(std::holds_alternative<LoadError>(s));
}

TEST(HostileInput, ProblemJsonReplacesInvalidUtf8) {
  Problem p{errc::not_found, "no route for \xff\xfe", "/a\xc0\xaf"};
  p.errors.push_back({"/x\xed\xa0\x80", "bad \xf8"});
  const json http = problem_json(p, "/v1/\xff%2F\xe9", "rid\x80");
  std::string text;
  ASSERT_NO_THROW(text = http.dump());
  EXPECT_EQ(http["instance"], "/v1/\xef\xbf\xbd%2F\xef\xbf\xbd");
  EXPECT_EQ(http["detail"], "no route for \xef\xbf\xbd\xef\xbf\xbd");
  EXPECT_EQ(http["field"], "/a\xef\xbf\xbd\xef\xbf\xbd");
  EXPECT_EQ(http["request_id"], "rid\xef\xbf\xbd");
  EXPECT_EQ(http["errors"][0]["detail"], "bad \xef\xbf\xbd");
  const json raw_id = std::string("id\xff");
  const json ws = ws_error_json(p, &raw_id, 0);
  ASSERT_NO_THROW(text = ws.dump());
  EXPECT_EQ(ws["id"], "id\xef\xbf\xbd");
  // Valid text passes through unchanged, a numeric id stays a number.
  const json n = 7;
  EXPECT_EQ(problem_json(Problem{errc::not_found, "caf\xc3\xa9"}, "/\xe2\x82\xac", "")["instance"], "/\xe2\x82\xac");
  EXPECT_EQ(ws_error_json(p, &n, 0)["id"], 7);
}

TEST(HostileInput, Utf8Validator) {
  EXPECT_TRUE(is_utf8(""));
  EXPECT_TRUE(is_utf8("plain"));
  EXPECT_TRUE(is_utf8("\xc2\x80\xdf\xbf"));
  EXPECT_TRUE(is_utf8("\xe0\xa0\x80\xed\x9f\xbf\xee\x80\x80"));
  EXPECT_TRUE(is_utf8("\xf0\x90\x80\x80\xf4\x8f\xbf\xbf"));
  EXPECT_TRUE(is_utf8(std::string("\0", 1)));
  for (std::string bad : {"\x80", "\xc0\xaf", "\xc1\xbf", "\xe0\x9f\xbf", "\xed\xa0\x80", "\xf0\x8f\xbf\xbf",
                          "\xf4\x90\x80\x80", "\xf5\x80\x80\x80", "\xff", "\xc2", "\xe2\x82", "\xf0\x90\x80"})
    EXPECT_FALSE(is_utf8(bad)) << json(utf8_or_replaced(bad)).dump();
  EXPECT_EQ(utf8_or_replaced("a\xe2\x82"), "a\xef\xbf\xbd\xef\xbf\xbd");
  EXPECT_EQ(utf8_or_replaced("\xe2\x82\xac"), "\xe2\x82\xac");
  // Agrees with nlohmann's strict serialiser on every 1..3-byte string of a few
  // interesting bytes.
  const unsigned char bytes[] = {0x00, 0x41, 0x7f, 0x80, 0xbf, 0xc0, 0xc2, 0xdf, 0xe0, 0xed, 0xef, 0xf0, 0xf4, 0xf5, 0xff, 0xa0, 0x9f, 0x90, 0x8f};
  for (unsigned char a : bytes)
    for (unsigned char b : bytes)
      for (unsigned char c : bytes) {
        for (std::size_t len = 1; len <= 3; ++len) {
          const char raw[] = {static_cast<char>(a), static_cast<char>(b), static_cast<char>(c)};
          const std::string s(raw, len);
          bool nlohmann_ok = true;
          try {
            (void)json(s).dump();
          } catch (const json::type_error&) {
            nlohmann_ok = false;
          }
          EXPECT_EQ(is_utf8(s), nlohmann_ok) << json(utf8_or_replaced(s)).dump();
          EXPECT_NO_THROW((void)json(utf8_or_replaced(s)).dump());
        }
      }
}

}  // namespace
}  // namespace d4gr::api
