// POST /v1/tokens bodies (api::parse_create_token): the rules the REST handler
// used to check inline, plus user ids validated like session user ids.
#include <gtest/gtest.h>

#include <string>

#include "d4gr/api/messages.hpp"

namespace d4gr::api {
namespace {

using nlohmann::json;

Result<CreateToken> parse(const char* text, const JsonLimits& limits = {}) {
  return parse_create_token(json::parse(text), limits);
}

void expect_problem(const Result<CreateToken>& r, errc code, const std::string& field) {
  ASSERT_FALSE(r.ok()) << "expected " << code_name(code) << " at " << field;
  EXPECT_EQ(code_name(r.problem().code), code_name(code)) << r.problem().detail;
  EXPECT_EQ(r.problem().field, field) << r.problem().detail;
  EXPECT_FALSE(r.problem().detail.empty());
}

TEST(CreateToken, EachScope) {
  auto admin = parse(R"({"scope":"admin","label":"ops"})");
  ASSERT_TRUE(admin.ok());
  EXPECT_EQ(admin->scope, TokenScope::admin);
  EXPECT_TRUE(admin->user_ids.empty());
  EXPECT_EQ(admin->label, "ops");

  auto device = parse(R"({"scope":"device","user_ids":["alice"]})");
  ASSERT_TRUE(device.ok());
  EXPECT_EQ(device->scope, TokenScope::device);
  EXPECT_EQ(device->user_ids, std::vector<std::string>{"alice"});
  EXPECT_EQ(device->label, "");

  auto carer = parse(R"({"scope":"caregiver","user_ids":["alice","bob@x.org","c:3"]})");
  ASSERT_TRUE(carer.ok());
  EXPECT_EQ(carer->scope, TokenScope::caregiver);
  EXPECT_EQ(carer->user_ids, (std::vector<std::string>{"alice", "bob@x.org", "c:3"}));
  EXPECT_TRUE(parse(R"({"scope":"caregiver"})").ok());  // a caregiver assigned nobody yet
  EXPECT_EQ(to_string(TokenScope::caregiver), "caregiver");
}

TEST(CreateToken, ShapeAndMembers) {
  expect_problem(parse(R"([])"), errc::wrong_type, "");
  expect_problem(parse(R"({"scope":"admin","users":[]})"), errc::unknown_field, "/users");
  expect_problem(parse(R"({"user_ids":["a"]})"), errc::missing_field, "/scope");
  expect_problem(parse(R"({"scope":1})"), errc::wrong_type, "/scope");
  expect_problem(parse(R"({"scope":"root"})"), errc::invalid_value, "/scope");
  expect_problem(parse(R"({"scope":"caregiver","user_ids":"alice"})"), errc::wrong_type, "/user_ids");
}

TEST(CreateToken, ScopeAndUserCount) {
  expect_problem(parse(R"({"scope":"admin","user_ids":["alice"]})"), errc::invalid_value, "/user_ids");
  expect_problem(parse(R"({"scope":"device"})"), errc::invalid_value, "/user_ids");
  expect_problem(parse(R"({"scope":"device","user_ids":[]})"), errc::invalid_value, "/user_ids");
  expect_problem(parse(R"({"scope":"device","user_ids":["a","b"]})"), errc::invalid_value, "/user_ids");
  JsonLimits two;
  two.max_token_users = 2;
  EXPECT_TRUE(parse(R"({"scope":"caregiver","user_ids":["a","b"]})", two).ok());
  expect_problem(parse(R"({"scope":"caregiver","user_ids":["a","b","c"]})", two), errc::invalid_value, "/user_ids");
}

TEST(CreateToken, UserIdsFollowTheSessionRule) {
  expect_problem(parse(R"({"scope":"caregiver","user_ids":["alice",7]})"), errc::wrong_type, "/user_ids/1");
  expect_problem(parse(R"({"scope":"caregiver","user_ids":["alice",""]})"), errc::invalid_value, "/user_ids/1");
  expect_problem(parse(R"({"scope":"device","user_ids":["a b"]})"), errc::invalid_value, "/user_ids/0");
  expect_problem(parse(R"({"scope":"caregiver","user_ids":["ok","ok2","../x"]})"), errc::invalid_value, "/user_ids/2");
  const std::string long_id(kMaxUserIdLength + 1, 'u');
  expect_problem(parse_create_token({{"scope", "device"}, {"user_ids", {long_id}}}, {}), errc::invalid_value,
                 "/user_ids/0");
  EXPECT_TRUE(parse_create_token({{"scope", "device"}, {"user_ids", {long_id.substr(1)}}}, {}).ok());
  // Exactly the ids a session accepts.
  for (std::string id : {"alice", "a b", "", "x/y", "caf\xc3\xa9"}) {
    const bool session_ok = parse_create_session({{"domain", "kitchen"}, {"user_id", id}}, {}).ok();
    const bool token_ok = parse_create_token({{"scope", "device"}, {"user_ids", {id}}}, {}).ok();
    EXPECT_EQ(token_ok, session_ok) << id;
    EXPECT_EQ(token_ok, valid_user_id(id)) << id;
  }
}

TEST(CreateToken, Label) {
  expect_problem(parse(R"({"scope":"admin","label":5})"), errc::wrong_type, "/label");
  const std::string longest(kMaxTokenLabelLength, 'l');
  auto ok = parse_create_token({{"scope", "admin"}, {"label", longest}}, {});
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok->label, longest);
  expect_problem(parse_create_token({{"scope", "admin"}, {"label", longest + "l"}}, {}), errc::string_too_long, "/label");
}

}  // namespace
}  // namespace d4gr::api
