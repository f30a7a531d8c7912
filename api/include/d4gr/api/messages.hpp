// d4gr/api/messages.hpp — the REST and WebSocket message shapes (nlohmann-json).
//
// Requests are parsed here, strictly: every refusal is a Problem naming the
// offending member by JSON pointer (problem.hpp), so the server can answer
// without touching any state. Replies are serialised here, from engine values,
// so the HTTP and the WebSocket surfaces say the same thing in the same words;
// logged events (history items, stream frames, the events of a step reply)
// have one shape, the event object of event_log.hpp. docs/server.md documents
// every shape.
//
// Nothing here does I/O or knows about sockets, storage or threads.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include <nlohmann/json.hpp>

#include "d4gr/api/problem.hpp"
#include "d4gr/api/rules.hpp"
#include "d4gr/dialogue.hpp"
#include "d4gr/domain.hpp"
#include "d4gr/recognizer.hpp"
#include "d4gr/session.hpp"

namespace d4gr::api {

// A value or the problem that prevented it.
template <class T>
class Result {
 public:
  Result(T value) : v_(std::move(value)) {}        // NOLINT: implicit on purpose
  Result(Problem problem) : v_(std::move(problem)) {}  // NOLINT
  bool ok() const noexcept { return v_.index() == 0; }
  explicit operator bool() const noexcept { return ok(); }
  T& value() { return std::get<0>(v_); }
  const T& value() const { return std::get<0>(v_); }
  T& operator*() { return value(); }
  T* operator->() { return &value(); }
  const Problem& problem() const { return std::get<1>(v_); }

 private:
  std::variant<T, Problem> v_;
};

struct JsonLimits {
  int max_depth = 16;                // nesting of arrays and objects
  std::size_t max_string = 4096;     // any string or member name in a request
  std::size_t max_speech = 1000;     // speech `text`
  std::size_t max_id = 128;          // client (envelope) ids; user ids follow rules.hpp
  std::size_t max_token_users = 1000;  // POST /v1/tokens `user_ids`
};

// Parses a request body / WebSocket text under the limits: malformed_json
// (with the parser's position), json_too_deep, string_too_long (with field).
Result<nlohmann::json> parse_document(std::string_view text, const JsonLimits& limits);

// POST /v1/sessions: {user_id?, domain, policy?, seed?, sensor_reliability?}.
struct CreateSession {
  std::optional<std::string> user_id;  // required unless the token is a device token
  std::string domain;
  PolicyKind policy = PolicyKind::d4gr;
  std::optional<std::uint64_t> seed;   // [0, 2^63)
  std::optional<double> sensor_reliability;  // [0.5, 1]
};
Result<CreateSession> parse_create_session(const nlohmann::json& body, const JsonLimits& limits);

// POST /v1/tokens: {scope, user_ids?, label?}. Unknown members are refused;
// every user id must satisfy valid_user_id (422 invalid_value at its pointer,
// e.g. "/user_ids/2"); an admin token has no users, a device token exactly one,
// a caregiver token any number up to limits.max_token_users; `label` is a
// string of at most kMaxTokenLabelLength bytes. Duplicate ids are kept (the
// store removes them).
enum class TokenScope { admin, device, caregiver };  // the same names as storage::TokenScope
std::string_view to_string(TokenScope scope) noexcept;
struct CreateToken {
  TokenScope scope = TokenScope::device;
  std::vector<std::string> user_ids;  // in the document's order
  std::string label;
};
Result<CreateToken> parse_create_token(const nlohmann::json& body, const JsonLimits& limits);

// POST /v1/sessions/{id}/events: {readings: {"faucet_1.state": "on", ...}, time?}.
// `time` is the client's clock, integer milliseconds since the Unix epoch.
struct SensorEvent {
  std::vector<SensorReading> readings;  // one per named sensor, in the document's order
  std::optional<std::int64_t> time_ms;
};
// `allowed_extra` lists members tolerated besides readings/time (the WebSocket
// envelope's `type` and `id`).
Result<SensorEvent> parse_sensor_event(const nlohmann::json& body, const Domain& domain,
                                       std::span<const std::string_view> allowed_extra = {});

// POST /v1/sessions/{id}/speech: {text}.
struct Speech {
  std::string text;
};
Result<Speech> parse_speech(const nlohmann::json& body, const JsonLimits& limits,
                            std::span<const std::string_view> allowed_extra = {});

// WebSocket client frame: {type: "sensor"|"speech"|"ping", id?, ...}. `id` is
// a string or an integer, echoed in replies.
struct Envelope {
  std::string type;
  nlohmann::json id;  // null when absent
};
Result<Envelope> parse_envelope(const nlohmann::json& frame, const JsonLimits& limits);

// ---- serialisation ----

// {"faucet_1.state": "on", ...}
nlohmann::json readings_json(const Domain& domain, std::span<const SensorReading> readings);
// {kind:"wait"} | {kind:"ask", question:{step,text}} | {kind:"inform", instruction:{step,text,probability}}
nlohmann::json decision_json(const Domain& domain, const Decision& decision);
nlohmann::json question_json(const Domain& domain, const Question& q);
nlohmann::json instruction_json(const Domain& domain, const Instruction& i);

// Shannon entropy, in bits, of the normalised distribution (0 if it sums to 0).
double entropy_bits(std::span<const double> weights);

// The belief after a step. `last` is the inference of the latest sensor event
// (the current step's posterior); nullptr before the first event.
//   {step, goals:[{goal,text,probability}] (normalised, most likely first),
//    entropy, current_step:{candidates:[{step,text,probability}], other_happen,
//    wrong_step_suspected} | null, next_steps:[{step,text,probability}],
//    explanation_count, wrong_step_handled, restarted, bad_sensors:[...],
//    open_question:{step,text} | null}
// `with_world` adds world:{sensor:{value:probability}} (the marginals).
nlohmann::json belief_json(const Session& session, const StepInference* last, bool with_world,
                           std::size_t max_next_steps = 5);

// GET /next-instruction: {goal:{goal,text,probability}|null, instructions:[{step,text,probability}]}
nlohmann::json next_instruction_json(const Session& session, std::size_t max_count = 3);

// One history item (a row of the session's log).
struct HistoryItem {
  std::int64_t seq = 0;
  std::int64_t time_ms = 0;
  std::string_view kind;
  std::string_view payload;  // JSON text
};
// {session_id, events:[event objects (event_log.hpp: {seq,time,kind,id?,data})], next_after, has_more}
nlohmann::json history_page_json(std::string_view session_id, std::span<const HistoryItem> items, bool has_more);

// `object_text` (a JSON object) with the members of `extra` (an object) added
// in front. The members must not already be in `object_text`.
std::string splice_object(const nlohmann::json& extra, std::string_view object_text);
// The world marginals alone: {sensor: {value: probability}} (belief_json's `world`).
nlohmann::json world_json(const Session& session);

}  // namespace d4gr::api
