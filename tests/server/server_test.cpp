// Integration tests of d4gr-server: the real binary on 127.0.0.1, driven by a
// real HTTP / WebSocket client (harness.hpp). Beliefs are checked against a
// local engine Session fed the same inputs with the same seed: the server
// must answer exactly what the engine computes.
#include <gtest/gtest.h>
#include <signal.h>

#include <atomic>
#include <mutex>
#include <set>
#include <thread>

#include "d4gr/api/domain_json.hpp"
#include "d4gr/api/messages.hpp"
#include "d4gr/session.hpp"
#include "harness.hpp"

namespace d4gr::test {
namespace {

std::shared_ptr<const Domain> kitchen() {
  static auto d = [] {
    auto r = api::load_domain_file(D4GR_SOURCE_DIR "/domains/kitchen.json");
    return std::get<std::shared_ptr<const Domain>>(r);
  }();
  return d;
}

Scenario case11() {
  auto r = api::load_scenario_file(D4GR_SOURCE_DIR "/domains/scenarios/kitchen/case11.json", *kitchen());
  return std::get<Scenario>(r);
}

// The readings a step's effects produce (a perfect sensor).
json readings_of(StepId s) {
  const Domain& d = *kitchen();
  json j = json::object();
  for (const auto& e : d.steps[static_cast<std::size_t>(s)].effect) {
    const auto& a = d.attributes[static_cast<std::size_t>(e.attribute)];
    j[a.id] = a.values[static_cast<std::size_t>(e.value)];
  }
  return j;
}

std::vector<SensorReading> readings_vec(StepId s) {
  std::vector<SensorReading> v;
  for (const auto& e : kitchen()->steps[static_cast<std::size_t>(s)].effect) v.push_back({e.attribute, e.value});
  std::sort(v.begin(), v.end(), [](auto& a, auto& b) { return a.attribute < b.attribute; });
  return v;
}

Session local_session(PolicyKind p, std::uint64_t seed) {
  SessionConfig c;
  c.policy = p;
  return Session(kitchen(), c, seed);
}

json without(json j, std::initializer_list<const char*> keys) {
  for (auto k : keys) j.erase(k);
  return j;
}

bool is_problem(const http_result& r, int status, const std::string& code) {
  if (r.status != status) return false;
  if (r.header("content-type") != "application/problem+json") return false;
  auto j = r.json_body();
  return j.is_object() && j.value("code", "") == code && j.value("status", 0) == status && j.contains("title") &&
         j.contains("detail") && j.contains("type");
}

class ServerTest : public ::testing::Test {
 protected:
  static inline server_process* srv = nullptr;
  static inline std::string admin, alice, bob, carol;

  static void SetUpTestSuite() {
    srv = new server_process();
    admin = srv->create_token("admin");
    alice = srv->create_token("device", {"alice"});
    bob = srv->create_token("device", {"bob"});
    carol = srv->create_token("caregiver", {"alice"});
    ASSERT_FALSE(alice.empty());
    ASSERT_TRUE(srv->start({"--events-per-second", "10000", "--events-burst", "10000", "--max-sessions-per-user", "100"}))
        << srv->log();
  }
  static void TearDownTestSuite() {
    EXPECT_EQ(srv->terminate(), 0) << srv->log();
    // Tokens never reach the log (not even the access_token query of a WebSocket).
    const std::string log = srv->log();
    for (const auto* t : {&admin, &alice, &bob, &carol}) EXPECT_EQ(log.find(*t), std::string::npos);
    delete srv;
    srv = nullptr;
  }

  std::string create(const std::string& token, const std::string& policy, std::uint64_t seed,
                     const std::string& user = "") {
    http_client c(srv->port());
    json body{{"domain", "kitchen"}, {"policy", policy}, {"seed", seed}};
    if (!user.empty()) body["user_id"] = user;
    auto r = c.post("/v1/sessions", body, token);
    EXPECT_EQ(r.status, 201) << r.body;
    return r.json_body().value("id", "");
  }
  std::int64_t last_seq(const std::string& id) {
    http_client c(srv->port());
    return c.get("/v1/sessions/" + id, admin).json_body().value("last_seq", std::int64_t{-1});
  }
  json history(const std::string& id) {
    http_client c(srv->port());
    json all = json::array();
    std::int64_t after = 0;
    for (;;) {
      auto page = c.get("/v1/sessions/" + id + "/history?after=" + std::to_string(after) + "&limit=50", admin).json_body();
      for (auto& e : page["events"]) all.push_back(e);
      if (!page.value("has_more", false)) break;
      after = page["next_after"].get<std::int64_t>();
    }
    return all;
  }
};

TEST_F(ServerTest, HealthEndpointsAreOpenAndMetricsArePrometheusText) {
  http_client c(srv->port());
  EXPECT_EQ(c.get("/healthz", "").status, 200);
  auto ready = c.get("/readyz", "");
  EXPECT_EQ(ready.status, 200);
  EXPECT_EQ(ready.json_body()["store"]["journal_mode"], on_postgresql() ? "postgresql" : "wal");
  auto m = c.get("/metrics", "");
  EXPECT_EQ(m.status, 200);
  for (const char* name : {"d4gr_http_requests_total", "d4gr_step_duration_seconds_bucket", "d4gr_sessions_open",
                           "d4gr_websocket_connections", "d4gr_sqlite_commit_seconds_bucket"})
    EXPECT_NE(m.body.find(name), std::string::npos) << name;
  EXPECT_TRUE(is_problem(c.get("/v1/domains", ""), 401, "unauthorized"));
}

TEST_F(ServerTest, DomainsAreListedAndServed) {
  http_client c(srv->port());
  auto list = c.get("/v1/domains", carol).json_body();
  std::set<std::string> names;
  for (auto& d : list["domains"]) names.insert(d["name"].get<std::string>());
  EXPECT_TRUE(names.count("kitchen") && names.count("blocks")) << list.dump();
  auto k = c.get("/v1/domains/kitchen", alice);
  EXPECT_EQ(k.status, 200);
  EXPECT_EQ(k.json_body()["name"], "kitchen");
  EXPECT_TRUE(is_problem(c.get("/v1/domains/nope", alice), 404, "domain_not_found"));
}

// The whole kitchen Case 11 dialogue over REST, checked step by step against the engine.
TEST_F(ServerTest, KitchenCase11OverRest) {
  const std::uint64_t seed = 11;
  const std::string id = create(alice, "d4gr", seed);
  Session local = local_session(PolicyKind::d4gr, seed);
  std::optional<StepInference> last;
  http_client c(srv->port());
  std::int64_t expected_seq = 0;
  int questions = 0;
  json replied = json::array();  // every event object the step replies carried
  // A step reply carries the step's events: its own seqs, in order, ending at last_seq.
  auto check_events = [&](const json& reply, const std::string& input) {
    const json events = reply.value("events", json());
    ASSERT_TRUE(events.is_array() && !events.empty()) << reply.dump();
    EXPECT_EQ(events[0]["kind"], input);
    for (const auto& e : events) {
      EXPECT_EQ(e["seq"].get<std::int64_t>(), ++expected_seq);
      replied.push_back(e);
    }
    EXPECT_EQ(reply["last_seq"].get<std::int64_t>(), expected_seq);
    EXPECT_FALSE(reply.contains("seq"));
  };
  for (const auto& step : case11().steps) {
    auto r = c.post("/v1/sessions/" + id + "/events", {{"readings", readings_of(step.step)}}, alice);
    ASSERT_EQ(r.status, 200) << r.body;
    auto body = r.json_body();
    StepOutcome o = local.observe(readings_vec(step.step));
    last = o.inference;
    EXPECT_EQ(body["decision"], api::decision_json(*kitchen(), o.decision));
    EXPECT_EQ(body["belief"], api::belief_json(local, &*last, true));
    check_events(body, "sensor");
    EXPECT_EQ(body["events"].back()["kind"], "belief");
    EXPECT_EQ(body["events"].back()["data"]["decision"], body["decision"]);
    if (o.decision.kind == DecisionKind::ask) {
      ++questions;
      const bool right = o.decision.question->step == step.step;
      const std::string said = right ? "yes, I did" : "no, I didn't";
      auto s = c.post("/v1/sessions/" + id + "/speech", {{"text", said}}, alice);
      ASSERT_EQ(s.status, 200) << s.body;
      AnswerOutcome a = local.answer(said);
      auto sb = s.json_body();
      EXPECT_EQ(sb["answer"], std::string(to_string(a.answer)));
      EXPECT_EQ(sb["applied"], a.applied);
      EXPECT_EQ(sb["decision"], api::decision_json(*kitchen(), a.decision));
      EXPECT_EQ(sb["belief"], api::belief_json(local, &*last, true));
      check_events(sb, "speech");
      EXPECT_EQ(sb["events"][0]["data"]["answer"], std::string(to_string(a.answer)));
    }
  }
  // GET /belief and /next-instruction answer the last acknowledged state.
  auto b = c.get("/v1/sessions/" + id + "/belief", carol).json_body();
  EXPECT_EQ(b["last_seq"].get<std::int64_t>(), expected_seq);
  EXPECT_EQ(without(b, {"session_id", "last_seq"}), api::belief_json(local, &*last, true));
  auto n = c.get("/v1/sessions/" + id + "/next-instruction", alice).json_body();
  EXPECT_EQ(without(n, {"session_id", "last_seq"}), api::next_instruction_json(local));
  // The history holds every input and output, in order, numbered 1..N.
  auto h = history(id);
  ASSERT_EQ(static_cast<std::int64_t>(h.size()), expected_seq);
  std::size_t sensors = 0, beliefs = 0, qs = 0;
  for (std::size_t i = 0; i < h.size(); ++i) {
    EXPECT_EQ(h[i]["seq"].get<std::int64_t>(), static_cast<std::int64_t>(i + 1));
    const auto k = h[i]["kind"].get<std::string>();
    sensors += k == "sensor";
    beliefs += k == "belief";
    qs += k == "question";
  }
  EXPECT_EQ(sensors, case11().steps.size());
  EXPECT_GE(qs, static_cast<std::size_t>(questions));
  EXPECT_GE(beliefs, sensors);
  // One shape: the events of the step replies are the history items, member for member.
  EXPECT_EQ(replied, h);
  // Ending it: the history stays; inputs are refused with 409 and nothing is written.
  auto e = c.request("DELETE", "/v1/sessions/" + id, "", alice);
  ASSERT_EQ(e.status, 200) << e.body;
  EXPECT_EQ(e.json_body()["status"], "ended");
  const auto ended_seq = last_seq(id);
  EXPECT_TRUE(is_problem(c.post("/v1/sessions/" + id + "/events", {{"readings", readings_of(0)}}, alice), 409, "session_ended"));
  EXPECT_TRUE(is_problem(c.post("/v1/sessions/" + id + "/speech", {{"text", "yes"}}, alice), 409, "session_ended"));
  EXPECT_TRUE(is_problem(c.request("DELETE", "/v1/sessions/" + id, "", alice), 409, "session_ended"));
  EXPECT_EQ(last_seq(id), ended_seq);
  EXPECT_EQ(history(id).back()["kind"], "end");
}

// The same dialogue over one WebSocket: ack, question, belief frames with seq and echoed ids.
TEST_F(ServerTest, KitchenCase11OverWebSocket) {
  // always_ask: a question at every step, so every frame type appears.
  const std::uint64_t seed = 1111;
  const std::string id = create(alice, "always_ask", seed);
  Session local = local_session(PolicyKind::always_ask, seed);
  std::optional<StepInference> last;
  ws_client ws(srv->port(), "/v1/sessions/" + id + "/ws", alice);
  ASSERT_TRUE(ws.connected()) << ws.handshake_status();
  std::int64_t seq = 0;
  int n = 0;
  auto expect_frames = [&](int client_id, const std::string& input, const Decision& d, const json& belief) {
    auto ack = ws.read();
    ASSERT_TRUE(ack) << "no ack";
    EXPECT_EQ((*ack)["kind"], input);
    EXPECT_FALSE(ack->contains("type")) << ack->dump();
    EXPECT_EQ((*ack)["id"], client_id);
    EXPECT_EQ((*ack)["seq"].get<std::int64_t>(), ++seq);
    EXPECT_EQ((*ack)["data"]["source"], "ws");
    if (d.question || d.instruction) {
      auto f = ws.read();
      ASSERT_TRUE(f);
      EXPECT_EQ((*f)["kind"], d.question ? "question" : "instruction");
      EXPECT_EQ((*f)["seq"].get<std::int64_t>(), ++seq);
      if (d.question) {
        EXPECT_EQ((*f)["data"]["text"], d.question->text);
      }
    }
    if (!belief.is_null()) {
      auto f = ws.read();
      ASSERT_TRUE(f);
      EXPECT_EQ((*f)["kind"], "belief");
      EXPECT_EQ((*f)["seq"].get<std::int64_t>(), ++seq);
      EXPECT_EQ((*f)["id"], client_id);
      EXPECT_EQ((*f)["data"]["decision"], api::decision_json(*kitchen(), d));
      EXPECT_EQ(without((*f)["data"], {"decision", "step_completed", "closed_unanswered"}), without(belief, {"world"}));
    }
  };
  for (const auto& step : case11().steps) {
    ws.send({{"type", "sensor"}, {"id", ++n}, {"readings", readings_of(step.step)}});
    StepOutcome o = local.observe(readings_vec(step.step));
    last = o.inference;
    expect_frames(n, "sensor", o.decision, api::belief_json(local, &*last, true));
    if (o.decision.kind == DecisionKind::ask) {
      const std::string said = o.decision.question->step == step.step ? "yes" : "no";
      ws.send({{"type", "speech"}, {"id", ++n}, {"text", said}});
      AnswerOutcome a = local.answer(said);
      expect_frames(n, "speech", a.decision, a.applied ? api::belief_json(local, &*last, true) : json());
    }
  }
  ws.send({{"type", "ping"}, {"id", "p1"}});
  auto pong = ws.read();
  ASSERT_TRUE(pong);
  EXPECT_EQ((*pong)["type"], "pong");
  EXPECT_EQ((*pong)["id"], "p1");
  EXPECT_EQ((*pong)["last_seq"].get<std::int64_t>(), seq);
  EXPECT_FALSE(pong->contains("seq"));
  EXPECT_EQ(last_seq(id), seq);
  ws.close();
}

TEST_F(ServerTest, ResumeAfterADroppedConnectionReplaysWhatWasMissed) {
  const std::string id = create(alice, "htn", 5);
  const auto steps = case11().steps;
  std::vector<json> seen;
  std::int64_t seen_seq = 0;
  {
    ws_client ws(srv->port(), "/v1/sessions/" + id + "/ws", alice);
    ASSERT_TRUE(ws.connected());
    for (int i = 0; i < 3; ++i) {
      ws.send({{"type", "sensor"}, {"id", i}, {"readings", readings_of(steps[static_cast<std::size_t>(i)].step)}});
      for (;;) {  // ack then belief (htn never asks)
        auto f = ws.read();
        ASSERT_TRUE(f);
        seen.push_back(*f);
        seen_seq = (*f)["seq"].get<std::int64_t>();
        if ((*f)["kind"] == "belief") break;
      }
    }
    ws.drop();  // no close frame: the connection just dies
  }
  // Meanwhile the robot goes on over REST.
  http_client c(srv->port());
  json acked;
  for (int i = 3; i < 6; ++i) {
    auto r = c.post("/v1/sessions/" + id + "/events", {{"readings", readings_of(steps[static_cast<std::size_t>(i)].step)}}, alice);
    ASSERT_EQ(r.status, 200);
    acked = r.json_body();
  }
  const auto last = acked["last_seq"].get<std::int64_t>();
  // Reconnect with ?after=: first everything missed, in order, then live frames.
  ws_client ws(srv->port(), "/v1/sessions/" + id + "/ws?after=" + std::to_string(seen_seq), alice, /*query_token=*/true);
  ASSERT_TRUE(ws.connected());
  auto h = history(id);
  for (std::int64_t s = seen_seq + 1; s <= last; ++s) {
    auto f = ws.read();
    ASSERT_TRUE(f) << "missing seq " << s;
    EXPECT_EQ((*f)["seq"].get<std::int64_t>(), s);
    EXPECT_EQ(*f, h[static_cast<std::size_t>(s - 1)]);  // one shape: the frame is the history item
  }
  ws.send({{"type", "sensor"}, {"id", "live"}, {"readings", readings_of(steps[6].step)}});
  auto f = ws.read();
  ASSERT_TRUE(f);
  EXPECT_EQ((*f)["seq"].get<std::int64_t>(), last + 1);
  EXPECT_EQ((*f)["id"], "live");
  // A replay of the whole stream equals what the first connection saw.
  ws_client again(srv->port(), "/v1/sessions/" + id + "/ws?after=0", alice);
  for (const auto& frame : seen) {
    auto g = again.read();
    ASSERT_TRUE(g);
    EXPECT_EQ(*g, frame);
  }
}

TEST_F(ServerTest, TwoWatchersSeeTheSameOrderedStreamAndACaregiverOnlyWatches) {
  const std::string id = create(alice, "always_ask", 7);
  ws_client robot(srv->port(), "/v1/sessions/" + id + "/ws", alice);
  ws_client caregiver(srv->port(), "/v1/sessions/" + id + "/ws", carol);
  ASSERT_TRUE(robot.connected());
  ASSERT_TRUE(caregiver.connected());
  // Both are attached once a ping round-trips on each (attach happens before the first read).
  robot.send({{"type", "ping"}});
  ASSERT_TRUE(robot.read());
  caregiver.send({{"type", "ping"}});
  ASSERT_TRUE(caregiver.read());
  const auto steps = case11().steps;
  for (int i = 0; i < 4; ++i) {
    robot.send({{"type", "sensor"}, {"id", i}, {"readings", readings_of(steps[static_cast<std::size_t>(i)].step)}});
    if (i == 1) robot.send({{"type", "speech"}, {"id", "s"}, {"text", "yes"}});
  }
  const auto final_seq = [&] {
    std::int64_t s = 0;
    eventually([&] {
      s = last_seq(id);
      return s >= 14;
    });
    return s;
  }();
  std::vector<json> a, b;
  while (static_cast<std::int64_t>(a.size()) < final_seq) {
    auto f = robot.read();
    ASSERT_TRUE(f);
    a.push_back(*f);
  }
  while (static_cast<std::int64_t>(b.size()) < final_seq) {
    auto f = caregiver.read();
    ASSERT_TRUE(f);
    b.push_back(*f);
  }
  EXPECT_EQ(a, b);
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_EQ(a[i]["seq"].get<std::int64_t>(), static_cast<std::int64_t>(i + 1));
  // The caregiver cannot send; nothing is written.
  caregiver.send({{"type", "sensor"}, {"id", "x"}, {"readings", readings_of(steps[4].step)}});
  auto err = caregiver.read();
  ASSERT_TRUE(err);
  EXPECT_EQ((*err)["type"], "error");
  EXPECT_EQ((*err)["code"], "forbidden");
  EXPECT_EQ((*err)["id"], "x");
  EXPECT_EQ(last_seq(id), final_seq);
}

TEST_F(ServerTest, EveryErrorClassIsAProblemAndWritesNothing) {
  const std::string id = create(alice, "htn", 3);
  http_client c(srv->port());
  const std::string ev = "/v1/sessions/" + id + "/events";
  ASSERT_EQ(c.post(ev, {{"readings", readings_of(0)}}, alice).status, 200);
  const auto before = last_seq(id);
  auto check = [&](const http_result& r, int status, const std::string& code, const std::string& field = "") {
    EXPECT_TRUE(is_problem(r, status, code)) << r.status << " " << r.body;
    if (!field.empty()) {
      EXPECT_EQ(r.json_body().value("field", ""), field) << r.body;
    }
    EXPECT_FALSE(r.header("x-request-id").empty());
  };
  check(c.request("POST", ev, "{\"readings\": ", alice), 400, "malformed_json");
  check(c.request("POST", ev, "", alice), 400, "malformed_json");
  check(c.request("POST", ev, std::string(100, '[') + std::string(100, ']'), alice), 400, "json_too_deep");
  check(c.post(ev, json::array(), alice), 422, "wrong_type");
  check(c.post(ev, {{"readings", json::array()}}, alice), 422, "wrong_type", "/readings");
  check(c.post(ev, {{"readings", {{"faucet_1.state", 1}}}}, alice), 422, "wrong_type", "/readings/faucet_1.state");
  check(c.post(ev, {{"readings", {{"nope.state", "on"}}}}, alice), 422, "unknown_sensor", "/readings/nope.state");
  check(c.post(ev, {{"readings", {{"faucet_1.state", "purple"}}}}, alice), 422, "unknown_sensor_value",
        "/readings/faucet_1.state");
  check(c.post(ev, {{"readings", json::object()}}, alice), 422, "invalid_value", "/readings");
  check(c.post(ev, {{"readings", readings_of(1)}, {"tme", 5}}, alice), 422, "unknown_field", "/tme");
  check(c.post(ev, {{"readings", readings_of(1)}, {"time", "noon"}}, alice), 422, "wrong_type", "/time");
  check(c.post(ev, {}, alice), 422, "wrong_type");
  check(c.post("/v1/sessions/" + id + "/speech", {{"text", 42}}, alice), 422, "wrong_type", "/text");
  check(c.post("/v1/sessions/" + id + "/speech", {{"text", std::string(5000, 'a')}}, alice), 422, "string_too_long", "/text");
  check(c.request("POST", ev, std::string(70 * 1024, ' '), alice), 413, "body_too_large");
  check(c.post("/v1/sessions/ses_unknown/events", {{"readings", readings_of(1)}}, alice), 404, "session_not_found");
  check(c.get("/v1/sessions/ses_unknown", admin), 404, "session_not_found");
  check(c.post(ev, {{"readings", readings_of(1)}}, ""), 401, "unauthorized");
  check(c.post(ev, {{"readings", readings_of(1)}}, "d4gr_not_a_real_token_at_all_000000000000000"), 401, "unauthorized");
  // Another user's token: the session does not exist for it.
  check(c.post(ev, {{"readings", readings_of(1)}}, bob), 404, "session_not_found");
  check(c.get("/v1/sessions/" + id, bob), 404, "session_not_found");
  check(c.get("/v1/sessions/" + id + "/belief", bob), 404, "session_not_found");
  check(c.get("/v1/sessions/" + id + "/history", bob), 404, "session_not_found");
  check(c.request("DELETE", "/v1/sessions/" + id, "", bob), 404, "session_not_found");
  ws_client intruder(srv->port(), "/v1/sessions/" + id + "/ws", bob);
  EXPECT_FALSE(intruder.connected());
  EXPECT_EQ(intruder.handshake_status(), 404);
  ws_client anonymous(srv->port(), "/v1/sessions/" + id + "/ws", "");
  EXPECT_EQ(anonymous.handshake_status(), 401);
  // A caregiver reads but never writes.
  EXPECT_EQ(c.get("/v1/sessions/" + id + "/belief", carol).status, 200);
  check(c.post(ev, {{"readings", readings_of(1)}}, carol), 403, "forbidden");
  check(c.post("/v1/sessions", {{"domain", "kitchen"}, {"user_id", "alice"}}, carol), 403, "forbidden");
  check(c.post("/v1/sessions", {{"domain", "kitchen"}, {"user_id", "bob"}}, alice), 403, "forbidden", "/user_id");
  check(c.post("/v1/sessions", {{"domain", "attic"}}, alice), 422, "unknown_domain", "/domain");
  check(c.post("/v1/sessions", {{"domain", "kitchen"}, {"policy", "random"}}, alice), 422, "invalid_value", "/policy");
  check(c.post("/v1/sessions", {{"domain", "kitchen"}, {"seed", -1}}, alice), 422, "invalid_value", "/seed");
  check(c.post("/v1/sessions", {{"domain", "kitchen"}, {"sensor_reliability", 2}}, alice), 422, "invalid_value",
        "/sensor_reliability");
  check(c.request("PATCH", ev, "{}", alice), 405, "method_not_allowed");
  check(c.get("/v1/nothing", alice), 404, "not_found");
  check(c.get("/v1/sessions/" + id + "/history?after=x", alice), 400, "invalid_parameter", "?after");
  check(c.request("GET", "/healthz", "", "", {{"X-Big", std::string(9000, 'x')}}), 431, "headers_too_large");
  // Domains: only an admin loads them, and only valid ones.
  check(c.request("PUT", "/v1/domains/tiny", "{}", alice), 403, "forbidden");
  auto bad = c.request("PUT", "/v1/domains/tiny", R"({"format":"d4gr-domain","version":1,"name":"tiny"})", admin);
  check(bad, 422, "invalid_domain");
  EXPECT_FALSE(bad.json_body()["errors"].empty()) << bad.body;
  EXPECT_EQ(last_seq(id), before);
  // A valid domain document is accepted, served and usable.
  json tiny = c.get("/v1/domains/kitchen", admin).json_body();
  tiny["name"] = "tiny";
  auto put = c.request("PUT", "/v1/domains/tiny", tiny.dump(), admin);
  EXPECT_EQ(put.status, 201) << put.body;
  EXPECT_EQ(c.get("/v1/domains/tiny", alice).json_body().value("name", ""), "tiny");
  EXPECT_EQ(c.post("/v1/sessions", {{"domain", "tiny"}, {"policy", "htn"}}, alice).status, 201);
  EXPECT_EQ(c.request("PUT", "/v1/domains/tiny", tiny.dump(), admin).status, 200);
  check(c.request("PUT", "/v1/domains/other", tiny.dump(), admin), 422, "invalid_domain", "/name");
  // %2F stays inside its segment: the name "../escape" is refused, never a path.
  check(c.request("PUT", "/v1/domains/..%2Fescape", tiny.dump(), admin), 400, "invalid_parameter");
  check(c.request("PUT", "/v1/domains/Bad-Name", tiny.dump(), admin), 400, "invalid_parameter");
  // Speech with no open question: recorded and ignored.
  auto s = c.post("/v1/sessions/" + id + "/speech", {{"text", "yes"}}, alice);
  ASSERT_EQ(s.status, 200) << s.body;
  EXPECT_EQ(s.json_body()["applied"], false);
  EXPECT_EQ(last_seq(id), before + 1);
  EXPECT_EQ(history(id).back()["kind"], "speech");
}

TEST_F(ServerTest, ListsShowOnlyTheTokensUsers) {
  const std::string a = create(alice, "htn", 1);
  const std::string b = create(bob, "htn", 2);
  http_client c(srv->port());
  auto ids = [&](const std::string& token, const std::string& q) {
    std::set<std::string> out;
    const json body = c.get("/v1/sessions" + q, token).json_body();
    for (auto& s : body["sessions"]) out.insert(s["id"].get<std::string>());
    return out;
  };
  EXPECT_TRUE(ids(alice, "").count(a));
  EXPECT_FALSE(ids(alice, "").count(b));
  EXPECT_TRUE(ids(alice, "?user_id=bob").empty());
  EXPECT_TRUE(ids(carol, "").count(a));
  EXPECT_FALSE(ids(carol, "").count(b));
  EXPECT_TRUE(ids(admin, "?user_id=bob").count(b));
  // Admin manages tokens over HTTP too; the secret is shown once.
  auto t = c.post("/v1/tokens", {{"scope", "device"}, {"user_ids", {"dave"}}}, admin);
  ASSERT_EQ(t.status, 201) << t.body;
  const std::string dave = t.json_body()["token"];
  EXPECT_EQ(c.get("/v1/sessions", dave).status, 200);
  EXPECT_EQ(c.get("/v1/tokens", dave).status, 403);
  auto listed = c.get("/v1/tokens", admin);
  EXPECT_EQ(listed.body.find(dave), std::string::npos);  // no secret, no hash
}

// Separate servers: small limits, and processes that are killed.
TEST(ServerLimits, RateLimitIdleTimeoutAndSessionsPerUser) {
  server_process srv;
  const std::string alice = srv.create_token("device", {"alice"});
  ASSERT_TRUE(srv.start({"--events-per-second", "0.2", "--events-burst", "2", "--ws-idle-timeout", "2",
                         "--max-sessions-per-user", "2"}))
      << srv.log();
  http_client c(srv.port());
  auto r = c.post("/v1/sessions", {{"domain", "kitchen"}, {"policy", "htn"}}, alice);
  ASSERT_EQ(r.status, 201);
  const std::string id = r.json_body()["id"];
  ASSERT_EQ(c.post("/v1/sessions", {{"domain", "kitchen"}}, alice).status, 201);
  auto third = c.post("/v1/sessions", {{"domain", "kitchen"}}, alice);
  EXPECT_TRUE(is_problem(third, 409, "too_many_sessions")) << third.body;
  const std::string ev = "/v1/sessions/" + id + "/events";
  EXPECT_EQ(c.post(ev, {{"readings", readings_of(0)}}, alice).status, 200);
  EXPECT_EQ(c.post(ev, {{"readings", readings_of(1)}}, alice).status, 200);
  auto limited = c.post(ev, {{"readings", readings_of(2)}}, alice);
  EXPECT_TRUE(is_problem(limited, 429, "rate_limited")) << limited.body;
  EXPECT_GE(std::stoi(limited.header("retry-after")), 1);
  EXPECT_EQ(c.get("/v1/sessions/" + id, alice).json_body()["last_seq"], 4);  // 2 x (sensor, belief)
  // Over WebSocket the same limit is an error frame.
  ws_client ws(srv.port(), "/v1/sessions/" + id + "/ws", alice);
  ASSERT_TRUE(ws.connected());
  ws.send({{"type", "sensor"}, {"id", 9}, {"readings", readings_of(2)}});
  auto err = ws.read();
  ASSERT_TRUE(err);
  EXPECT_EQ((*err)["code"], "rate_limited");
  EXPECT_EQ((*err)["id"], 9);
  EXPECT_GE((*err)["retry_after"].get<int>(), 1);
  // Now stay silent (no reads, so no pongs): closed with 1001 at the idle timeout.
  ASSERT_TRUE(eventually([&] { return srv.log().find("websocket idle timeout") != std::string::npos; },
                         std::chrono::seconds(20)));
  while (ws.read(std::chrono::seconds(5))) {
  }
  EXPECT_EQ(ws.close_code(), 1001) << ws.last_error();
  EXPECT_NE(ws.close_reason().find("idle"), std::string::npos);
  // Oversized WebSocket message: 1009.
  ws_client big(srv.port(), "/v1/sessions/" + id + "/ws", alice);
  big.send_text(std::string(70 * 1024, ' '));
  while (big.read(std::chrono::seconds(5))) {
  }
  // The server refuses the frame at its header and closes with 1009 (logged);
  // whether the client still reads the close frame depends on TCP timing.
  EXPECT_TRUE(eventually([&] { return srv.log().find("closed with 1009") != std::string::npos; }));
  if (big.close_code() != 0) {
    EXPECT_EQ(big.close_code(), 1009);
  }
  EXPECT_EQ(srv.terminate(), 0);
}

TEST(ServerLimits, SlowReaderIsClosedAndTheSessionGoesOn) {
  server_process srv;
  const std::string alice = srv.create_token("device", {"alice"});
  ASSERT_TRUE(srv.start({"--events-per-second", "10000", "--events-burst", "10000", "--ws-queue-messages", "16",
                         "--ws-send-buffer", "4096"}))
      << srv.log();
  http_client c(srv.port());
  const std::string id = c.post("/v1/sessions", {{"domain", "kitchen"}, {"policy", "htn"}}, alice).json_body()["id"];
  ws_client slow(srv.port(), "/v1/sessions/" + id + "/ws", alice, false, /*receive_buffer=*/2048);
  ASSERT_TRUE(slow.connected());
  slow.send({{"type", "ping"}});
  ASSERT_TRUE(slow.read());  // attached; from now on it reads nothing
  const auto steps = case11().steps;
  // The session keeps serving while its watcher stalls; the watcher is dropped, not buffered.
  for (int i = 0; i < 300 && (i % 20 != 0 || srv.log().find("slow reader closed") == std::string::npos); ++i)
    ASSERT_EQ(c.post("/v1/sessions/" + id + "/events", {{"readings", readings_of(steps[static_cast<std::size_t>(i) % steps.size()].step)}}, alice)
                  .status,
              200);
  EXPECT_TRUE(eventually([&] { return srv.log().find("slow reader closed") != std::string::npos; }));
  EXPECT_TRUE(eventually([&] {
    auto m = http_client(srv.port()).get("/metrics", "").body;
    return m.find("d4gr_websocket_closed_slow_total 1") != std::string::npos;
  }));
  while (slow.read(std::chrono::seconds(10))) {
  }
  if (slow.close_code() != 0) {
    EXPECT_EQ(slow.close_code(), 1008);
  }
  EXPECT_EQ(c.post("/v1/sessions/" + id + "/events", {{"readings", readings_of(steps[0].step)}}, alice).status, 200);
  EXPECT_EQ(srv.terminate(), 0);
}

TEST(ServerDurability, SigkillMidLoadLosesNothingAcknowledged) {
  server_process srv;
  const std::string admin = srv.create_token("admin");
  ASSERT_TRUE(srv.start({"--events-per-second", "10000", "--events-burst", "10000"})) << srv.log();
  constexpr int sessions = 8;
  std::vector<std::string> ids;
  {
    http_client c(srv.port());
    for (int i = 0; i < sessions; ++i) {
      auto r = c.post("/v1/sessions", {{"domain", "kitchen"}, {"policy", i % 2 ? "htn" : "always_ask"}, {"seed", 100 + i},
                                       {"user_id", "u" + std::to_string(i)}},
                      admin);
      ASSERT_EQ(r.status, 201);
      ids.push_back(r.json_body()["id"]);
    }
  }
  // Acknowledged replies, per session, by the seq of their sensor event.
  std::mutex mutex;
  std::vector<std::map<std::int64_t, json>> acked(sessions);
  std::atomic<int> total{0};
  std::atomic<bool> stop{false};
  const auto steps = case11().steps;
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&, t] {
      try {
        http_client c(srv.port());
        for (std::size_t k = 0; !stop; ++k) {
          const int s = t * 2 + static_cast<int>(k % 2);
          auto r = c.post("/v1/sessions/" + ids[static_cast<std::size_t>(s)] + "/events",
                          {{"readings", readings_of(steps[(k / 2) % steps.size()].step)}}, admin);
          if (r.status != 200) break;
          auto j = r.json_body();
          std::lock_guard lock(mutex);
          acked[static_cast<std::size_t>(s)][j["events"][0]["seq"].get<std::int64_t>()] = j;
          ++total;
        }
      } catch (...) {
        // the server died under us: expected
      }
    });
  const bool loaded = eventually([&] { return total.load() >= 150; }, std::chrono::seconds(60));
  srv.kill_hard();  // mid-load: requests are in flight
  stop = true;
  for (auto& th : threads) th.join();
  ASSERT_TRUE(loaded) << srv.log();

  ASSERT_TRUE(srv.start()) << srv.log();
  http_client c(srv.port());
  for (int s = 0; s < sessions; ++s) {
    const std::string& id = ids[static_cast<std::size_t>(s)];
    json events = json::array();
    for (std::int64_t after = 0;;) {
      auto page = c.get("/v1/sessions/" + id + "/history?after=" + std::to_string(after) + "&limit=1000", admin).json_body();
      for (auto& e : page["events"]) events.push_back(e);
      if (!page["has_more"].get<bool>()) break;
      after = page["next_after"].get<std::int64_t>();
    }
    std::map<std::int64_t, json> by_seq;
    for (auto& e : events) by_seq[e["seq"].get<std::int64_t>()] = e;
    // Every acknowledged event is there, with the belief that was acknowledged.
    for (const auto& [seq, reply] : acked[static_cast<std::size_t>(s)]) {
      ASSERT_TRUE(by_seq.count(seq)) << id << " lost acknowledged seq " << seq;
      EXPECT_EQ(by_seq[seq]["kind"], "sensor");
      const auto last = reply["last_seq"].get<std::int64_t>();
      ASSERT_TRUE(by_seq.count(last));
      EXPECT_EQ(by_seq[last], reply["events"].back());
      EXPECT_EQ(without(by_seq[last]["data"], {"decision", "step_completed", "closed_unanswered"}),
                without(reply["belief"], {"world"}));
    }
    // The restored session answers exactly the belief of its last durable step.
    auto b = c.get("/v1/sessions/" + id + "/belief", admin).json_body();
    ASSERT_FALSE(events.empty());
    const json last_belief = [&] {
      for (auto it = events.rbegin(); it != events.rend(); ++it)
        if ((*it)["kind"] == "belief") return (*it)["data"];
      return json();
    }();
    EXPECT_EQ(without(b, {"session_id", "last_seq", "world"}),
              without(last_belief, {"decision", "step_completed", "closed_unanswered"}));
    if (!acked[static_cast<std::size_t>(s)].empty()) {
      const auto& newest = acked[static_cast<std::size_t>(s)].rbegin()->second;
      if (newest["last_seq"] == b["last_seq"]) {
        EXPECT_EQ(without(b, {"session_id", "last_seq"}), newest["belief"]);
      }
    }
    // And it goes on where it stopped.
    auto r = c.post("/v1/sessions/" + id + "/events", {{"readings", readings_of(steps[0].step)}}, admin);
    ASSERT_EQ(r.status, 200) << r.body;
    EXPECT_EQ(r.json_body()["events"][0]["seq"].get<std::int64_t>(), events.back()["seq"].get<std::int64_t>() + 1);
  }
  EXPECT_EQ(srv.log().find("differs from the logged one"), std::string::npos);
  EXPECT_EQ(srv.terminate(), 0);
}

TEST(ServerShutdown, SigtermClosesWebSocketsWith1001AndKeepsEverything) {
  server_process srv;
  const std::string alice = srv.create_token("device", {"alice"});
  ASSERT_TRUE(srv.start()) << srv.log();
  std::string id;
  {
    http_client c(srv.port());
    auto r = c.post("/v1/sessions", {{"domain", "kitchen"}, {"policy", "htn"}}, alice);
    id = r.json_body()["id"];
  }
  ws_client ws(srv.port(), "/v1/sessions/" + id + "/ws", alice);
  ASSERT_TRUE(ws.connected());
  ws.send({{"type", "sensor"}, {"id", 1}, {"readings", readings_of(0)}});
  ASSERT_TRUE(ws.read());  // ack
  ASSERT_TRUE(ws.read());  // belief
  std::thread term([&] { EXPECT_EQ(srv.terminate(), 0); });
  while (ws.read(std::chrono::seconds(20))) {
  }
  term.join();
  EXPECT_EQ(ws.close_code(), 1001);
  EXPECT_NE(srv.log().find("\"msg\":\"stopped\""), std::string::npos);
  ASSERT_TRUE(srv.start()) << srv.log();
  http_client c(srv.port());
  auto s = c.get("/v1/sessions/" + id, alice).json_body();
  EXPECT_EQ(s["status"], "open");
  EXPECT_EQ(s["last_seq"], 2);
  EXPECT_EQ(srv.terminate(), 0);
}

TEST(ServerCli, TokenCreatePrintsOnlyTheTokenAndBackupWritesACopy) {
  D4GR_SKIP_ON_POSTGRESQL("backup is SQLite's online backup (PostgreSQL: pg_dump; ServerBackend.* checks the refusal)");
  server_process srv;
  auto r = run_command({D4GR_SERVER_BIN, "token", "create", "--db", srv.db(), "--scope", "caregiver", "--user", "a",
                        "--user", "b"});
  EXPECT_EQ(r.exit_code, 0);
  ASSERT_EQ(r.out.back(), '\n');
  const std::string secret = r.out.substr(0, r.out.size() - 1);
  EXPECT_EQ(secret.find('\n'), std::string::npos);
  EXPECT_EQ(secret.rfind("d4gr_", 0), 0u);
  EXPECT_NE(run_command({D4GR_SERVER_BIN, "token", "create", "--db", srv.db(), "--scope", "device"}).exit_code, 0);
  auto b = run_command({D4GR_SERVER_BIN, "backup", srv.dir() + "/copy.db", "--db", srv.db()});
  EXPECT_EQ(b.exit_code, 0);
  auto listed = run_command({D4GR_SERVER_BIN, "token", "list", "--db", srv.dir() + "/copy.db"});
  EXPECT_NE(listed.out.find("caregiver"), std::string::npos);
  EXPECT_EQ(listed.out.find(secret), std::string::npos);
}

}  // namespace
}  // namespace d4gr::test
