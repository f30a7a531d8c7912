// d4gr/api/event_log.hpp — the durable event log of a session, and the one
// event object every surface shows.
//
// Two things live here.
//
// 1. The codec of the log. Each step appends rows (kind, payload JSON text)
//    to the store; these are their typed values. `encode` is the only writer
//    of payload text and `decode` the only reader (restore, roll-back). The
//    text is the format existing databases hold, byte for byte: member names
//    and order are those the server has always written (nlohmann objects dump
//    their members sorted; a belief payload is its step members spliced in
//    front of the belief summary's own text). Logs written before the splice
//    (a belief payload with every member sorted) decode the same; they simply
//    re-encode in today's order. docs/server.md "History events" lists the
//    members.
//
// 2. The event object, the one shape in which the server emits a logged event
//    — history items, WebSocket stream frames and the `events` of a REST step
//    reply are all exactly this:
//
//      {"seq": 7, "time": 1765777200000, "kind": "belief", "id": "c3", "data": {...}}
//
//    seq   the event's own seq in the session's log (1, 2, ...)
//    time  server time of the step, ms since the Unix epoch
//    kind  sensor | speech | end | question | instruction | belief
//    id    the client's id of the input that caused it (WebSocket `id`),
//          absent when there was none
//    data  the kind's members (the payload without `id`)
//
//    It is built from the payload text alone, without the domain, so a
//    history read needs no loaded session.
//
// Nothing here throws out: decode answers a Problem, the event object of a
// payload that is not a JSON object has `data: null`.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include <nlohmann/json.hpp>

#include "d4gr/api/messages.hpp"
#include "d4gr/api/problem.hpp"
#include "d4gr/dialogue.hpp"
#include "d4gr/domain.hpp"
#include "d4gr/recognizer.hpp"

namespace d4gr::api {

// ---- the log's typed values (one per kind) ----

// kind "sensor": {client_time?, id?, readings:{sensor: value}, source}
struct SensorLogged {
  std::vector<SensorReading> readings;  // decoded in attribute order (as parse_sensor_event)
  std::optional<std::int64_t> client_time;
  nlohmann::json client_id;  // null when absent; else a string or an integer
  std::string source;        // "http" | "ws"
};

// kind "speech": {answer, applied, id?, source, text}
struct SpeechLogged {
  std::string text;
  Answer answer = Answer::unclear;
  bool applied = false;
  nlohmann::json client_id;
  std::string source;
};

// kind "end": {source}
struct EndLogged {
  std::string source;
};

// kind "question": {step, text}
struct QuestionLogged {
  Question question;
};

// kind "instruction": {probability, step, text}
struct InstructionLogged {
  Instruction instruction;
};

// kind "belief": {closed_unanswered, decision, id?, step_completed, ...summary}
// `summary` is belief_json without world (any members: older logs hold fewer).
struct BeliefLogged {
  Decision decision;
  bool step_completed = false;
  bool closed_unanswered = false;
  nlohmann::json client_id;
  nlohmann::json summary = nlohmann::json::object();
};

using LoggedEvent =
    std::variant<SensorLogged, SpeechLogged, EndLogged, QuestionLogged, InstructionLogged, BeliefLogged>;

bool operator==(const SensorLogged& a, const SensorLogged& b);
bool operator==(const SpeechLogged& a, const SpeechLogged& b);
bool operator==(const EndLogged& a, const EndLogged& b);
bool operator==(const QuestionLogged& a, const QuestionLogged& b);
bool operator==(const InstructionLogged& a, const InstructionLogged& b);
bool operator==(const BeliefLogged& a, const BeliefLogged& b);

// The log kind of a value: "sensor", "speech", "end", "question", "instruction", "belief".
std::string_view kind_of(const LoggedEvent& event) noexcept;
// True for the kinds that are inputs (sensor, speech, end).
bool is_input_kind(std::string_view kind) noexcept;

struct EncodedEvent {
  std::string kind;
  std::string payload;  // JSON text, as stored
};

// The row of one event. Steps and sensors are named through `domain`.
EncodedEvent encode(const Domain& domain, const LoggedEvent& event);

// The value of one row. A Problem (never an exception) for an unknown kind,
// text that is not a JSON object, a missing or mistyped member, or a step,
// sensor or value the domain does not have; `field` is the JSON pointer into
// the payload.
Result<LoggedEvent> decode(const Domain& domain, std::string_view kind, std::string_view payload);

// Decisions as the log writes them (decision_json's shape):
// {kind:"wait"} | {kind:"ask", question:{step,text}} | {kind:"inform", instruction:{step,text,probability}}
Result<Decision> decode_decision(const Domain& domain, const nlohmann::json& j, const std::string& field = "/decision");

// ---- the event object ----

// {seq, time, kind, id?, data} of one logged row (see the top of this file).
nlohmann::json event_json(std::int64_t seq, std::int64_t time_ms, std::string_view kind, std::string_view payload_text);
// The same as text: what a WebSocket stream frame carries.
std::string event_text(std::int64_t seq, std::int64_t time_ms, std::string_view kind, std::string_view payload_text);

}  // namespace d4gr::api
