// WebSocket text frames through the envelope parser and dispatch into a real
// engine session on the kitchen domain, as websocket_session.cpp and
// live_session.cpp do it: parse_document -> parse_envelope -> by type
// parse_sensor_event / parse_speech -> Session::observe / Session::answer, and
// every frame the step produces serialised with a strict dump().
//
// Input: byte 0 configures the session (policy, sensor reliability, seed);
// the rest is up to kMaxFrames frames separated by '\n' (a newline inside a
// JSON text is only whitespace, so any frame can be written on one line).
// Refusals go out as ws_error_json(...).dump(), echoing the client's id.
#include <cstddef>
#include <cstdint>

#include "common.hpp"
#include "d4gr/session.hpp"

namespace {

using namespace d4gr;
using nlohmann::json;

std::shared_ptr<const Domain> g_kitchen;
constexpr int kMaxFrames = 12;

void send(const json& frame) { (void)frame.dump(); }  // strict: throws on invalid UTF-8

void error_frame(const api::Problem& p, const json* id, std::string_view frame_text) {
  fuzz::check_problem(p, frame_text.substr(0, 32), id);
}

SessionConfig config_of(std::uint8_t b) {
  SessionConfig c;
  // Mostly the cheap policies; d4gr with a small planning budget keeps
  // executions fast while still running the planner.
  static constexpr PolicyKind policies[] = {PolicyKind::htn, PolicyKind::always_ask, PolicyKind::greedy, PolicyKind::d4gr};
  c.policy = policies[b & 3];
  c.planner.simulations = 4;
  c.planner.max_depth = 4;
  if (b & 4) c.sensor_reliability = (b & 8) ? api::kMinSensorReliability : api::kMaxSensorReliability;
  return c;
}

void after_step(const Session& s, const StepInference* last, const Decision& d) {
  send(api::decision_json(s.domain(), d));
  if (d.question) send(api::question_json(s.domain(), *d.question));
  if (d.instruction) send(api::instruction_json(s.domain(), *d.instruction));
  send(api::belief_json(s, last, true));
  send(api::next_instruction_json(s));
}

void handle(Session& session, std::optional<StepInference>& last, std::string_view text) {
  api::JsonLimits limits;
  auto doc = api::parse_document(text, limits);
  if (!doc) return error_frame(doc.problem(), nullptr, text);
  auto env = api::parse_envelope(*doc, limits);
  if (!env) {
    const json* id = doc->is_object() && doc->contains("id") ? &(*doc)["id"] : nullptr;
    return error_frame(env.problem(), id, text);
  }
  const json id = env->id;
  fuzz::check(id.is_null() || id.is_string() || id.is_number_integer(), "envelope id type");
  if (env->type == "ping") {
    json pong{{"type", "pong"}, {"last_seq", 0}};
    if (!id.is_null()) pong["id"] = id;
    return send(pong);
  }
  static constexpr std::string_view extra[] = {"type", "id"};
  if (env->type == "sensor") {
    auto ev = api::parse_sensor_event(*doc, session.domain(), extra);
    if (!ev) return error_frame(ev.problem(), &id, text);
    StepOutcome o = session.observe(ev->readings);
    last = o.inference;
    json sensor{{"readings", api::readings_json(session.domain(), ev->readings)}, {"source", "ws"}};
    if (!id.is_null()) sensor["id"] = id;
    send(sensor);
    after_step(session, &*last, o.decision);
  } else {
    fuzz::check(env->type == "speech", "envelope type", env->type);
    auto sp = api::parse_speech(*doc, limits, extra);
    if (!sp) return error_frame(sp.problem(), &id, text);
    AnswerOutcome a = session.answer(sp->text);
    json speech{{"text", sp->text}, {"answer", to_string(a.answer)}, {"applied", a.applied}, {"source", "ws"}};
    if (!id.is_null()) speech["id"] = id;
    send(speech);
    if (a.applied) after_step(session, last ? &*last : nullptr, a.decision);
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  g_kitchen = fuzz::load_shipped("kitchen");
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  Session session(g_kitchen, config_of(data[0]), /*seed=*/data[0]);
  std::optional<StepInference> last;
  std::string_view rest(reinterpret_cast<const char*>(data + 1), size - 1);
  for (int n = 0; n < kMaxFrames && !rest.empty(); ++n) {
    const auto nl = rest.find('\n');
    handle(session, last, rest.substr(0, nl));
    if (nl == std::string_view::npos) break;
    rest.remove_prefix(nl + 1);
  }
  return 0;
}
