// The shared validation rules (rules.hpp) and their use by the parsers: the
// same user id is accepted or refused by sessions and tokens alike, and the
// domain loader accepts exactly the names valid_domain_name accepts.
#include "d4gr/api/rules.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "d4gr/api/domain_json.hpp"
#include "d4gr/api/messages.hpp"

namespace d4gr::api {
namespace {

using nlohmann::json;

TEST(Rules, UserIdAcceptsTheDocumentedAlphabet) {
  EXPECT_TRUE(valid_user_id("alice"));
  EXPECT_TRUE(valid_user_id("Bob_2"));
  EXPECT_TRUE(valid_user_id("carol.smith@example.org"));
  EXPECT_TRUE(valid_user_id("urn:user:42-x"));
  EXPECT_TRUE(valid_user_id("a"));
  EXPECT_TRUE(valid_user_id(std::string(kMaxUserIdLength, 'z')));
}

TEST(Rules, UserIdRefusesEverythingElse) {
  EXPECT_FALSE(valid_user_id(""));
  EXPECT_FALSE(valid_user_id(std::string(kMaxUserIdLength + 1, 'z')));
  for (std::string bad : {"a b", "a/b", "a%2F", "a\"b", "a}b", "a\nb", "a+b", "a#b", "caf\xc3\xa9", "x\xff"})
    EXPECT_FALSE(valid_user_id(bad)) << bad;
  EXPECT_FALSE(valid_user_id(std::string("a\0b", 3)));
}

TEST(Rules, DomainNameAcceptsWhatTheLoaderAccepts) {
  EXPECT_TRUE(valid_domain_name("kitchen"));
  EXPECT_TRUE(valid_domain_name("wang2017-kitchen"));  // the shipped name the old PUT rule refused
  EXPECT_TRUE(valid_domain_name("blocks_2"));
  EXPECT_TRUE(valid_domain_name("2017"));
  EXPECT_TRUE(valid_domain_name(std::string(kMaxDomainNameLength, 'k')));
}

TEST(Rules, DomainNameRefusesEverythingElse) {
  for (std::string bad : {"", "-kitchen", "_kitchen", "Kitchen", "kit chen", "kit/chen", "..", ".hidden", "k.json",
                          "k\xc3\xa9"})
    EXPECT_FALSE(valid_domain_name(bad)) << bad;
  EXPECT_FALSE(valid_domain_name(std::string(kMaxDomainNameLength + 1, 'k')));
}

TEST(Rules, SensorReliabilityIsTheClosedInterval) {
  EXPECT_TRUE(valid_sensor_reliability(kMinSensorReliability));
  EXPECT_TRUE(valid_sensor_reliability(kMaxSensorReliability));
  EXPECT_TRUE(valid_sensor_reliability(0.9));
  EXPECT_FALSE(valid_sensor_reliability(std::nextafter(kMinSensorReliability, 0.0)));
  EXPECT_FALSE(valid_sensor_reliability(std::nextafter(kMaxSensorReliability, 2.0)));
  EXPECT_FALSE(valid_sensor_reliability(std::numeric_limits<double>::quiet_NaN()));
  EXPECT_FALSE(valid_sensor_reliability(std::numeric_limits<double>::infinity()));
}

// ---- the rules as the parsers apply them ----

TEST(Rules, CreateSessionUsesTheUserIdRule) {
  const JsonLimits limits;
  EXPECT_TRUE(parse_create_session({{"domain", "kitchen"}, {"user_id", "a@b:c"}}, limits).ok());
  for (std::string bad : {std::string(), std::string("a b"), std::string(kMaxUserIdLength + 1, 'u')}) {
    auto r = parse_create_session({{"domain", "kitchen"}, {"user_id", bad}}, limits);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.problem().code, errc::invalid_value);
    EXPECT_EQ(r.problem().field, "/user_id");
  }
}

TEST(Rules, CreateSessionUsesTheReliabilityRule) {
  const JsonLimits limits;
  auto ok = parse_create_session({{"domain", "kitchen"}, {"sensor_reliability", kMinSensorReliability}}, limits);
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok->sensor_reliability, kMinSensorReliability);
  for (double bad : {0.49, 1.01, -1.0}) {
    auto r = parse_create_session({{"domain", "kitchen"}, {"sensor_reliability", bad}}, limits);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.problem().code, errc::invalid_value);
    EXPECT_EQ(r.problem().field, "/sensor_reliability");
  }
}

json light_domain(const std::string& name) {
  return {{"format", "d4gr-domain"},
          {"version", 1},
          {"name", name},
          {"objects",
           {{{"name", "light_1"},
             {"text", "the light"},
             {"attributes",
              {{{"name", "state"},
                {"values", {"on", "off"}},
                {"belief", {{"on", 0.1}, {"off", 0.9}}},
                {"true", "off"},
                {"sensor", {{"reliability", "nominal"}}}}}}}}},
          {"steps",
           {{{"name", "turn_on"},
             {"text", "turn on the light"},
             {"precondition", {{"light_1.state", "off"}}},
             {"effect", {{"light_1.state", "on"}}}}}},
          {"methods",
           {{{"name", "light_up"},
             {"text", "light up"},
             {"goal", true},
             {"start_steps", {"turn_on"}},
             {"branches", {{{"subtasks", {{{"task", "turn_on"}}}}}}}}}}};
}

TEST(Rules, DomainLoaderAgreesWithValidDomainName) {
  for (std::string name : {std::string("light"), std::string("wang2017-kitchen"), std::string("l_2"), std::string(kMaxDomainNameLength, 'l'), std::string("Light"), std::string("-light"),
                           std::string(kMaxDomainNameLength + 1, 'l')}) {
    auto r = parse_domain_document(light_domain(name));
    const bool loaded = std::holds_alternative<std::shared_ptr<const Domain>>(r);
    EXPECT_EQ(loaded, valid_domain_name(name)) << name << ": "
                                               << (loaded ? "loaded" : std::get<LoadError>(r).summary());
  }
}

}  // namespace
}  // namespace d4gr::api
