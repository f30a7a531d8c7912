// The durable event log's codec (api/event_log.hpp) and the event object.
#include "d4gr/api/event_log.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <iterator>
#include <set>
#include <string>
#include <vector>

#include "d4gr/api/domain_json.hpp"
#include "d4gr/session.hpp"

namespace d4gr::api {
namespace {

using nlohmann::json;

std::shared_ptr<const Domain> kitchen() {
  static const std::shared_ptr<const Domain> d = [] {
    auto loaded = load_domain_file(std::string(D4GR_SOURCE_DIR) + "/domains/kitchen.json");
    if (auto* err = std::get_if<LoadError>(&loaded)) {
      ADD_FAILURE() << err->summary();
      return std::shared_ptr<const Domain>();
    }
    return std::get<std::shared_ptr<const Domain>>(loaded);
  }();
  return d;
}

StepId step(const std::string& name) { return *kitchen()->find_step(name); }
SensorReading reading(const std::string& sensor, const std::string& value) {
  const auto a = *kitchen()->find_attribute(sensor);
  return {a, *kitchen()->attributes[static_cast<std::size_t>(a)].find_value(value)};
}

// encode -> decode gives the value back, and decode -> encode the same text.
void expect_round_trip(const LoggedEvent& value) {
  const Domain& d = *kitchen();
  const EncodedEvent row = encode(d, value);
  EXPECT_EQ(row.kind, kind_of(value));
  auto back = decode(d, row.kind, row.payload);
  ASSERT_TRUE(back.ok()) << row.kind << ": " << back.problem().detail << " " << row.payload;
  EXPECT_TRUE(back.value() == value) << row.kind << ": " << row.payload;
  EXPECT_EQ(encode(d, back.value()).payload, row.payload);
}

// ---- today's exact format: fixed rows as the server has written them ----

struct Sample {
  const char* kind;
  const char* payload;
};

// Written by hand from the writer (nlohmann objects dump their members sorted;
// a belief is {closed_unanswered, decision, id?, step_completed} spliced in
// front of the summary's own sorted text).
const Sample kToday[] = {
    {"sensor", R"({"client_time":1765777200000,"id":"c1","readings":{"faucet_1.state":"on","hand_1.soapy":"yes"},"source":"ws"})"},
    {"sensor", R"({"readings":{"faucet_1.state":"off"},"source":"http"})"},
    {"speech", R"({"answer":"no","applied":true,"id":7,"source":"ws","text":"no, I didn't"})"},
    {"speech", R"({"answer":"unclear","applied":false,"source":"http","text":"hmm"})"},
    {"end", R"({"source":"http"})"},
    {"question", R"({"step":"turn_on_faucet_1","text":"Did you just turn on the faucet?"})"},
    {"instruction", R"({"probability":0.8125,"step":"use_soap","text":"Please use the soap."})"},
    {"belief",
     R"({"closed_unanswered":false,"decision":{"kind":"ask","question":{"step":"turn_on_faucet_1","text":"Did you just turn on the faucet?"}},"id":"c1","step_completed":true,"bad_sensors":[],"current_step":{"candidates":[{"probability":0.75,"step":"turn_on_faucet_1","text":"turn on the faucet"}],"other_happen":false,"wrong_step_suspected":false},"entropy":1.5,"explanation_count":12,"finished_goals":[],"goals":[{"goal":"wash_hands","probability":0.5,"text":"wash your hands"}],"next_steps":[],"open_question":{"step":"turn_on_faucet_1","text":"Did you just turn on the faucet?"},"restarted":false,"step":1,"wrong_step_handled":false})"},
    {"belief",
     R"({"closed_unanswered":true,"decision":{"instruction":{"probability":0.25,"step":"use_soap","text":"Please use the soap."},"kind":"inform"},"step_completed":false,"bad_sensors":["hand_1.dry"],"current_step":null,"entropy":0,"explanation_count":1,"goals":[],"next_steps":[],"open_question":null,"restarted":true,"step":2,"wrong_step_handled":true})"},
    {"belief", R"({"closed_unanswered":false,"decision":{"kind":"wait"},"step_completed":false,"step":0})"},
};

TEST(EventLog, TodaysRowsDecodeAndEncodeBackByteForByte) {
  for (const auto& s : kToday) {
    auto v = decode(*kitchen(), s.kind, s.payload);
    ASSERT_TRUE(v.ok()) << s.kind << ": " << v.problem().detail << " at " << v.problem().field;
    EXPECT_EQ(kind_of(v.value()), s.kind);
    const EncodedEvent row = encode(*kitchen(), v.value());
    EXPECT_EQ(row.kind, s.kind);
    EXPECT_EQ(row.payload, s.payload);
  }
}

TEST(EventLog, TodaysRowsDecodeToTheRightValues) {
  const Domain& d = *kitchen();
  {
    auto v = decode(d, kToday[0].kind, kToday[0].payload);
    ASSERT_TRUE(v.ok());
    const auto& s = std::get<SensorLogged>(v.value());
    // Attribute order, as parse_sensor_event gives them.
    const std::vector<SensorReading> want = [] {
      std::vector<SensorReading> r{reading("faucet_1.state", "on"), reading("hand_1.soapy", "yes")};
      std::sort(r.begin(), r.end(), [](auto& x, auto& y) { return x.attribute < y.attribute; });
      return r;
    }();
    EXPECT_EQ(s.readings, want);
    EXPECT_EQ(s.client_time, 1765777200000);
    EXPECT_EQ(s.client_id, "c1");
    EXPECT_EQ(s.source, "ws");
  }
  {
    auto v = decode(d, kToday[1].kind, kToday[1].payload);
    ASSERT_TRUE(v.ok());
    const auto& s = std::get<SensorLogged>(v.value());
    EXPECT_FALSE(s.client_time);
    EXPECT_TRUE(s.client_id.is_null());
  }
  {
    auto v = decode(d, kToday[2].kind, kToday[2].payload);
    ASSERT_TRUE(v.ok());
    const auto& s = std::get<SpeechLogged>(v.value());
    EXPECT_EQ(s.text, "no, I didn't");
    EXPECT_EQ(s.answer, Answer::no);
    EXPECT_TRUE(s.applied);
    EXPECT_EQ(s.client_id, 7);
  }
  {
    auto v = decode(d, kToday[6].kind, kToday[6].payload);
    ASSERT_TRUE(v.ok());
    const auto& i = std::get<InstructionLogged>(v.value()).instruction;
    EXPECT_EQ(i.step, step("use_soap"));
    EXPECT_EQ(i.probability, 0.8125);
  }
  {
    auto v = decode(d, kToday[7].kind, kToday[7].payload);
    ASSERT_TRUE(v.ok());
    const auto& b = std::get<BeliefLogged>(v.value());
    EXPECT_EQ(b.decision.kind, DecisionKind::ask);
    ASSERT_TRUE(b.decision.question);
    EXPECT_EQ(b.decision.question->step, step("turn_on_faucet_1"));
    EXPECT_TRUE(b.step_completed);
    EXPECT_FALSE(b.closed_unanswered);
    EXPECT_EQ(b.client_id, "c1");
    // The summary is the rest: none of the step's members.
    for (const char* k : {"decision", "step_completed", "closed_unanswered", "id"}) EXPECT_FALSE(b.summary.contains(k)) << k;
    EXPECT_EQ(b.summary["step"], 1);
    EXPECT_EQ(b.summary["goals"][0]["goal"], "wash_hands");
  }
  {
    auto v = decode(d, kToday[8].kind, kToday[8].payload);
    ASSERT_TRUE(v.ok());
    const auto& b = std::get<BeliefLogged>(v.value());
    EXPECT_EQ(b.decision.kind, DecisionKind::inform);
    ASSERT_TRUE(b.decision.instruction);
    EXPECT_EQ(b.decision.instruction->probability, 0.25);
    EXPECT_TRUE(b.closed_unanswered);
  }
}

// Rows a server of the previous release wrote (tests/api/fixtures/event_log_rows.json,
// read out of its SQLite file: two kitchen sessions over REST and WebSocket,
// with client ids, a client time, an unapplied and an unclear answer, questions,
// an instruction and an end). Every row decodes and encodes back byte for byte.
TEST(EventLog, RowsOfThePreviousServerDecodeAndEncodeBackByteForByte) {
  std::ifstream in(std::string(D4GR_SOURCE_DIR) + "/tests/api/fixtures/event_log_rows.json");
  ASSERT_TRUE(in) << "tests/api/fixtures/event_log_rows.json";
  const json rows = json::parse(std::string(std::istreambuf_iterator<char>(in), {}));
  ASSERT_GE(rows.size(), 30u);
  std::set<std::string> kinds;
  for (const auto& r : rows) {
    const auto kind = r.at("kind").get<std::string>();
    const auto payload = r.at("payload").get<std::string>();
    auto v = decode(*kitchen(), kind, payload);
    ASSERT_TRUE(v.ok()) << r.dump() << ": " << v.problem().detail << " at " << v.problem().field;
    EXPECT_EQ(encode(*kitchen(), v.value()).payload, payload) << r["session"] << " seq " << r["seq"];
    kinds.insert(kind);
  }
  EXPECT_EQ(kinds, (std::set<std::string>{"sensor", "speech", "end", "question", "instruction", "belief"}));
}

// The first server wrote a belief as one object, every member sorted (the
// step's members among the summary's): it decodes to the same value.
TEST(EventLog, BeliefsOfTheFirstFormatDecodeTheSame) {
  const char* spliced =
      R"({"closed_unanswered":false,"decision":{"kind":"wait"},"id":3,"step_completed":true,"bad_sensors":[],"entropy":0.5,"step":4})";
  const char* sorted =
      R"({"bad_sensors":[],"closed_unanswered":false,"decision":{"kind":"wait"},"entropy":0.5,"id":3,"step":4,"step_completed":true})";
  auto a = decode(*kitchen(), "belief", spliced);
  auto b = decode(*kitchen(), "belief", sorted);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_TRUE(a.value() == b.value());
  EXPECT_EQ(encode(*kitchen(), b.value()).payload, spliced);  // re-encoded in today's order
}

// ---- every kind round-trips ----

TEST(EventLog, EveryKindRoundTrips) {
  const Question q{step("turn_on_faucet_1"), "Did you just turn on the faucet?"};
  const Instruction ins{step("use_soap"), "Please use the soap.", 0.1 + 0.2};  // a double that needs 17 digits
  std::vector<LoggedEvent> values = {
      SensorLogged{{reading("faucet_1.state", "on")}, std::nullopt, nullptr, "http"},
      SensorLogged{{reading("hand_1.soapy", "yes"), reading("faucet_1.state", "off")}, 1765777200123, "w-1", "ws"},
      SensorLogged{{reading("person_1.location", "wash_room")}, 0, 42, "ws"},
      SpeechLogged{"yes, I did", Answer::yes, true, nullptr, "http"},
      SpeechLogged{"no", Answer::no, true, "c9", "ws"},
      SpeechLogged{"where is my cat? \"quoted\" \xc3\xa9", Answer::unclear, false, 5, "ws"},
      EndLogged{"http"},
      QuestionLogged{q},
      InstructionLogged{ins},
      BeliefLogged{Decision{}, false, false, nullptr, json{{"step", 0}}},
      BeliefLogged{Decision{DecisionKind::ask, q, std::nullopt}, true, true, "c1", json{{"step", 3}, {"goals", json::array()}}},
      BeliefLogged{Decision{DecisionKind::inform, std::nullopt, ins}, false, true, 12, json::object()},
  };
  // Readings in attribute order: the order decode gives them.
  for (auto& v : values)
    if (auto* s = std::get_if<SensorLogged>(&v))
      std::sort(s->readings.begin(), s->readings.end(), [](auto& x, auto& y) { return x.attribute < y.attribute; });
  std::set<std::string> kinds;
  for (const auto& v : values) {
    expect_round_trip(v);
    kinds.insert(std::string(kind_of(v)));
  }
  EXPECT_EQ(kinds, (std::set<std::string>{"sensor", "speech", "end", "question", "instruction", "belief"}));
}

// A belief with a real summary (belief_json of a session after a step).
TEST(EventLog, ARealBeliefRoundTrips) {
  SessionConfig config;
  config.policy = PolicyKind::htn;
  Session session(kitchen(), config, 7);
  const std::vector<SensorReading> r{reading("faucet_1.state", "on")};
  StepOutcome o = session.observe(r);
  const json summary = belief_json(session, &o.inference, /*with_world=*/false);
  const BeliefLogged b{o.decision, o.step_completed, o.closed_unanswered, "r1", summary};
  expect_round_trip(b);
  // The payload is the step's members spliced in front of the summary's text.
  const std::string payload = encode(*kitchen(), b).payload;
  const std::string tail = summary.dump().substr(1);
  ASSERT_GE(payload.size(), tail.size());
  EXPECT_EQ(payload.substr(payload.size() - tail.size()), tail);
  EXPECT_EQ(payload.rfind(R"({"closed_unanswered":)", 0), 0u) << payload;
}

// ---- refusals ----

Problem refusal(std::string_view kind, std::string_view payload) {
  Result<LoggedEvent> r = Problem{errc::internal, "not decoded"};
  EXPECT_NO_THROW(r = decode(*kitchen(), kind, payload)) << kind << " " << payload;
  EXPECT_FALSE(r.ok()) << kind << " " << payload << " was accepted";
  return r.ok() ? Problem{errc::internal, "accepted"} : r.problem();
}

TEST(EventLog, AnUnknownKindIsRefused) {
  auto p = refusal("reboot", R"({"source":"http"})");
  EXPECT_EQ(p.code, errc::invalid_value);
  EXPECT_NE(p.detail.find("reboot"), std::string::npos) << p.detail;
  EXPECT_EQ(refusal("", "{}").code, errc::invalid_value);
  EXPECT_EQ(refusal("ack", R"({"source":"http"})").code, errc::invalid_value);  // a frame type, never a log kind
}

TEST(EventLog, TextThatIsNotAJsonObjectIsRefused) {
  for (const char* bad : {"", "{", R"({"source":"http")", "not json", R"({"source":"http"}x)", "1e400", "\xff\xfe"})
    EXPECT_EQ(refusal("end", bad).code, errc::malformed_json) << bad;
  for (const char* not_object : {"[]", "null", "\"end\"", "3"})
    EXPECT_EQ(refusal("end", not_object).code, errc::wrong_type) << not_object;
}

TEST(EventLog, AnUnknownStepIsRefused) {
  auto q = refusal("question", R"({"step":"fly_away","text":"Did you fly?"})");
  EXPECT_EQ(q.code, errc::invalid_value);
  EXPECT_EQ(q.field, "/step");
  EXPECT_NE(q.detail.find("fly_away"), std::string::npos);
  EXPECT_EQ(refusal("instruction", R"({"probability":0.5,"step":"fly_away","text":"Fly."})").field, "/step");
  auto b = refusal("belief",
                   R"({"closed_unanswered":false,"decision":{"kind":"ask","question":{"step":"fly_away","text":"?"}},"step_completed":false})");
  EXPECT_EQ(b.code, errc::invalid_value);
  EXPECT_EQ(b.field, "/decision/question/step");
}

TEST(EventLog, UnknownSensorsAndValuesAreRefused) {
  auto s = refusal("sensor", R"({"readings":{"oven_1.state":"on"},"source":"http"})");
  EXPECT_EQ(s.code, errc::unknown_sensor);
  EXPECT_EQ(s.field, "/readings/oven_1.state");
  auto v = refusal("sensor", R"({"readings":{"faucet_1.state":"dripping"},"source":"http"})");
  EXPECT_EQ(v.code, errc::unknown_sensor_value);
  EXPECT_EQ(refusal("sensor", R"({"readings":{"faucet_1.state":1},"source":"http"})").code, errc::wrong_type);
}

TEST(EventLog, MissingAndMistypedMembersAreRefused) {
  EXPECT_EQ(refusal("sensor", R"({"source":"http"})").field, "/readings");
  EXPECT_EQ(refusal("sensor", R"({"readings":{}})").field, "/source");
  EXPECT_EQ(refusal("sensor", R"({"client_time":"noon","readings":{},"source":"ws"})").field, "/client_time");
  EXPECT_EQ(refusal("sensor", R"({"id":[1],"readings":{},"source":"ws"})").field, "/id");
  EXPECT_EQ(refusal("speech", R"({"answer":"perhaps","applied":false,"source":"ws","text":"x"})").field, "/answer");
  EXPECT_EQ(refusal("speech", R"({"answer":"yes","applied":"yes","source":"ws","text":"x"})").field, "/applied");
  EXPECT_EQ(refusal("speech", R"({"answer":"yes","applied":true,"source":"ws"})").field, "/text");
  EXPECT_EQ(refusal("end", "{}").field, "/source");
  EXPECT_EQ(refusal("instruction", R"({"step":"use_soap","text":"Use soap."})").field, "/probability");
  EXPECT_EQ(refusal("belief", R"({"closed_unanswered":false,"step_completed":false})").field, "/decision");
  EXPECT_EQ(refusal("belief", R"({"closed_unanswered":false,"decision":{"kind":"dance"},"step_completed":false})").field,
            "/decision/kind");
  EXPECT_EQ(refusal("belief", R"({"closed_unanswered":false,"decision":{"kind":"ask"},"step_completed":false})").field,
            "/decision/question");
  EXPECT_EQ(refusal("belief", R"({"decision":{"kind":"wait"},"step_completed":false})").field, "/closed_unanswered");
}

// ---- the event object ----

TEST(EventObject, IsSeqTimeKindIdAndData) {
  const json e = event_json(7, 1765777200000, "belief", kToday[7].payload);
  EXPECT_EQ(e["seq"], 7);
  EXPECT_EQ(e["time"], 1765777200000);
  EXPECT_EQ(e["kind"], "belief");
  EXPECT_EQ(e["id"], "c1");
  json payload = json::parse(kToday[7].payload);
  payload.erase("id");
  EXPECT_EQ(e["data"], payload);
  EXPECT_EQ(e.size(), 5u);
  EXPECT_FALSE(e.contains("type"));
  // Without a client id there is no `id` member.
  const json end = event_json(9, 1, "end", R"({"source":"http"})");
  EXPECT_FALSE(end.contains("id"));
  EXPECT_EQ(end["data"], (json{{"source", "http"}}));
  // The text is the same object.
  EXPECT_EQ(json::parse(event_text(7, 1765777200000, "belief", kToday[7].payload)), e);
}

TEST(EventObject, APayloadThatIsNotAnObjectHasNullData) {
  json e;
  EXPECT_NO_THROW(e = event_json(1, 2, "sensor", "{oops"));
  EXPECT_TRUE(e["data"].is_null());
  EXPECT_NO_THROW(e = event_json(1, 2, "sensor", "1e400"));
  EXPECT_TRUE(e["data"].is_null());
  EXPECT_NO_THROW((void)event_text(1, 2, "speech", R"({"text":"\ud800"})"));
}

}  // namespace
}  // namespace d4gr::api
