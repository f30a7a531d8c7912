#include "d4gr/api/event_log.hpp"

#include <algorithm>

#include "json_error.hpp"

namespace d4gr::api {

using nlohmann::json;

namespace {

// ---- equality of the engine values (they define none) ----

bool same(const Question& a, const Question& b) { return a.step == b.step && a.text == b.text; }
bool same(const Instruction& a, const Instruction& b) {
  return a.step == b.step && a.text == b.text && a.probability == b.probability;
}
template <class T>
bool same(const std::optional<T>& a, const std::optional<T>& b) {
  if (a.has_value() != b.has_value()) return false;
  return !a || same(*a, *b);
}
bool same(const Decision& a, const Decision& b) {
  return a.kind == b.kind && same(a.question, b.question) && same(a.instruction, b.instruction);
}

// ---- decoding helpers ----

Problem missing(const std::string& field) { return {errc::missing_field, field + " is required", field}; }
Problem mistyped(const std::string& field, std::string_view expected) {
  return {errc::wrong_type, field + " must be " + std::string(expected), field};
}

// A member of `obj` that must be a string.
Result<std::string> string_member(const json& obj, const char* name, const std::string& parent) {
  const std::string field = pointer_append(parent, name);
  auto it = obj.find(name);
  if (it == obj.end()) return missing(field);
  if (!it->is_string()) return mistyped(field, "a string");
  return it->get<std::string>();
}

Result<bool> bool_member(const json& obj, const char* name, const std::string& parent) {
  const std::string field = pointer_append(parent, name);
  auto it = obj.find(name);
  if (it == obj.end()) return missing(field);
  if (!it->is_boolean()) return mistyped(field, "a boolean");
  return it->get<bool>();
}

// The client id: absent (null), a string or an integer.
Result<json> client_id_member(const json& obj) {
  auto it = obj.find("id");
  if (it == obj.end() || it->is_null()) return json();
  if (!it->is_string() && !it->is_number_integer()) return mistyped("/id", "a string or an integer");
  return *it;
}

Result<StepId> step_member(const Domain& d, const json& obj, const std::string& parent) {
  auto name = string_member(obj, "step", parent);
  if (!name) return name.problem();
  auto s = d.find_step(*name);
  if (!s)
    return Problem{errc::invalid_value, "domain \"" + d.name + "\" has no step \"" + *name + "\"",
                   pointer_append(parent, "step")};
  return *s;
}

Result<Question> question_of(const Domain& d, const json& j, const std::string& field) {
  if (!j.is_object()) return mistyped(field.empty() ? std::string("the payload") : field, "an object");
  auto s = step_member(d, j, field);
  if (!s) return s.problem();
  auto text = string_member(j, "text", field);
  if (!text) return text.problem();
  return Question{*s, std::move(*text)};
}

Result<Instruction> instruction_of(const Domain& d, const json& j, const std::string& field) {
  if (!j.is_object()) return mistyped(field.empty() ? std::string("the payload") : field, "an object");
  auto s = step_member(d, j, field);
  if (!s) return s.problem();
  auto text = string_member(j, "text", field);
  if (!text) return text.problem();
  const std::string pf = pointer_append(field, "probability");
  auto p = j.find("probability");
  if (p == j.end()) return missing(pf);
  if (!p->is_number()) return mistyped(pf, "a number");
  return Instruction{*s, std::move(*text), p->get<double>()};
}

std::optional<Answer> answer_from(std::string_view s) {
  for (Answer a : {Answer::yes, Answer::no, Answer::unclear})
    if (to_string(a) == s) return a;
  return std::nullopt;
}

Result<LoggedEvent> decode_sensor(const Domain& d, const json& p) {
  SensorLogged out;
  auto rd = p.find("readings");
  if (rd == p.end()) return missing("/readings");
  if (!rd->is_object()) return mistyped("/readings", "an object of sensor name to value");
  for (auto it = rd->begin(); it != rd->end(); ++it) {
    const std::string field = pointer_append("/readings", it.key());
    auto a = d.find_attribute(it.key());
    if (!a) return Problem{errc::unknown_sensor, "domain \"" + d.name + "\" has no sensor \"" + it.key() + "\"", field};
    if (!it.value().is_string()) return mistyped(field, "a string (one of the sensor's values)");
    auto v = d.attributes[static_cast<std::size_t>(*a)].find_value(it.value().get_ref<const std::string&>());
    if (!v)
      return Problem{errc::unknown_sensor_value,
                     "sensor \"" + it.key() + "\" has no value \"" + it.value().get<std::string>() + "\"", field};
    out.readings.push_back({*a, *v});
  }
  std::sort(out.readings.begin(), out.readings.end(),
            [](const SensorReading& x, const SensorReading& y) { return x.attribute < y.attribute; });
  if (auto t = p.find("client_time"); t != p.end() && !t->is_null()) {
    if (!t->is_number_integer()) return mistyped("/client_time", "an integer");
    out.client_time = t->get<std::int64_t>();
  }
  auto id = client_id_member(p);
  if (!id) return id.problem();
  out.client_id = std::move(*id);
  auto src = string_member(p, "source", "");
  if (!src) return src.problem();
  out.source = std::move(*src);
  return LoggedEvent{std::move(out)};
}

Result<LoggedEvent> decode_speech(const json& p) {
  SpeechLogged out;
  auto text = string_member(p, "text", "");
  if (!text) return text.problem();
  out.text = std::move(*text);
  auto ans = string_member(p, "answer", "");
  if (!ans) return ans.problem();
  auto a = answer_from(*ans);
  if (!a) return Problem{errc::invalid_value, "/answer \"" + *ans + "\" is not one of yes, no, unclear", "/answer"};
  out.answer = *a;
  auto applied = bool_member(p, "applied", "");
  if (!applied) return applied.problem();
  out.applied = *applied;
  auto id = client_id_member(p);
  if (!id) return id.problem();
  out.client_id = std::move(*id);
  auto src = string_member(p, "source", "");
  if (!src) return src.problem();
  out.source = std::move(*src);
  return LoggedEvent{std::move(out)};
}

Result<LoggedEvent> decode_belief(const Domain& d, json p) {
  BeliefLogged out;
  auto dec = p.find("decision");
  if (dec == p.end()) return missing("/decision");
  auto decision = decode_decision(d, *dec, "/decision");
  if (!decision) return decision.problem();
  out.decision = std::move(*decision);
  auto completed = bool_member(p, "step_completed", "");
  if (!completed) return completed.problem();
  out.step_completed = *completed;
  auto closed = bool_member(p, "closed_unanswered", "");
  if (!closed) return closed.problem();
  out.closed_unanswered = *closed;
  auto id = client_id_member(p);
  if (!id) return id.problem();
  out.client_id = std::move(*id);
  for (const char* k : {"decision", "step_completed", "closed_unanswered", "id"}) p.erase(k);
  out.summary = std::move(p);
  return LoggedEvent{std::move(out)};
}

}  // namespace

bool operator==(const SensorLogged& a, const SensorLogged& b) {
  return a.readings == b.readings && a.client_time == b.client_time && a.client_id == b.client_id &&
         a.source == b.source;
}
bool operator==(const SpeechLogged& a, const SpeechLogged& b) {
  return a.text == b.text && a.answer == b.answer && a.applied == b.applied && a.client_id == b.client_id &&
         a.source == b.source;
}
bool operator==(const EndLogged& a, const EndLogged& b) { return a.source == b.source; }
bool operator==(const QuestionLogged& a, const QuestionLogged& b) { return same(a.question, b.question); }
bool operator==(const InstructionLogged& a, const InstructionLogged& b) { return same(a.instruction, b.instruction); }
bool operator==(const BeliefLogged& a, const BeliefLogged& b) {
  return same(a.decision, b.decision) && a.step_completed == b.step_completed &&
         a.closed_unanswered == b.closed_unanswered && a.client_id == b.client_id && a.summary == b.summary;
}

std::string_view kind_of(const LoggedEvent& event) noexcept {
  struct {
    std::string_view operator()(const SensorLogged&) const { return "sensor"; }
    std::string_view operator()(const SpeechLogged&) const { return "speech"; }
    std::string_view operator()(const EndLogged&) const { return "end"; }
    std::string_view operator()(const QuestionLogged&) const { return "question"; }
    std::string_view operator()(const InstructionLogged&) const { return "instruction"; }
    std::string_view operator()(const BeliefLogged&) const { return "belief"; }
  } visitor;
  return std::visit(visitor, event);
}

bool is_input_kind(std::string_view kind) noexcept { return kind == "sensor" || kind == "speech" || kind == "end"; }

EncodedEvent encode(const Domain& domain, const LoggedEvent& event) {
  // The payloads are nlohmann objects (members dump sorted), exactly as the
  // server has always written them.
  struct {
    const Domain& d;
    std::string operator()(const SensorLogged& e) const {
      json j{{"readings", readings_json(d, e.readings)}, {"source", e.source}};
      if (e.client_time) j["client_time"] = *e.client_time;
      if (!e.client_id.is_null()) j["id"] = e.client_id;
      return j.dump();
    }
    std::string operator()(const SpeechLogged& e) const {
      json j{{"text", e.text}, {"answer", to_string(e.answer)}, {"applied", e.applied}, {"source", e.source}};
      if (!e.client_id.is_null()) j["id"] = e.client_id;
      return j.dump();
    }
    std::string operator()(const EndLogged& e) const { return json{{"source", e.source}}.dump(); }
    std::string operator()(const QuestionLogged& e) const { return question_json(d, e.question).dump(); }
    std::string operator()(const InstructionLogged& e) const { return instruction_json(d, e.instruction).dump(); }
    std::string operator()(const BeliefLogged& e) const {
      // The step's members in front of the summary's own text.
      json extra{{"decision", decision_json(d, e.decision)},
                 {"step_completed", e.step_completed},
                 {"closed_unanswered", e.closed_unanswered}};
      if (!e.client_id.is_null()) extra["id"] = e.client_id;
      return splice_object(extra, e.summary.is_object() ? e.summary.dump() : std::string("{}"));
    }
  } visitor{domain};
  return {std::string(kind_of(event)), std::visit(visitor, event)};
}

Result<Decision> decode_decision(const Domain& d, const json& j, const std::string& field) {
  if (!j.is_object()) return mistyped(field, "an object");
  auto kind = string_member(j, "kind", field);
  if (!kind) return kind.problem();
  Decision out;
  if (*kind == "wait") {
    out.kind = DecisionKind::wait;
  } else if (*kind == "ask") {
    out.kind = DecisionKind::ask;
    const std::string qf = pointer_append(field, "question");
    auto q = j.find("question");
    if (q == j.end()) return missing(qf);
    auto question = question_of(d, *q, qf);
    if (!question) return question.problem();
    out.question = std::move(*question);
  } else if (*kind == "inform") {
    out.kind = DecisionKind::inform;
    const std::string inf = pointer_append(field, "instruction");
    auto i = j.find("instruction");
    if (i == j.end()) return missing(inf);
    auto instruction = instruction_of(d, *i, inf);
    if (!instruction) return instruction.problem();
    out.instruction = std::move(*instruction);
  } else {
    return Problem{errc::invalid_value, pointer_append(field, "kind") + " \"" + *kind + "\" is not one of wait, ask, inform",
                   pointer_append(field, "kind")};
  }
  return out;
}

Result<LoggedEvent> decode(const Domain& domain, std::string_view kind, std::string_view payload) {
  try {
    if (!is_input_kind(kind) && kind != "question" && kind != "instruction" && kind != "belief")
      return Problem{errc::invalid_value,
                     "unknown event kind \"" + std::string(kind) +
                         "\" (known: sensor, speech, end, question, instruction, belief)"};
    json p;
    try {
      p = json::parse(payload.begin(), payload.end());
    } catch (const json::exception& e) {
      return Problem{errc::malformed_json, "the " + std::string(kind) + " payload: " + detail::json_error_detail(e)};
    }
    if (!p.is_object()) return mistyped("the payload", "a JSON object");
    if (kind == "sensor") return decode_sensor(domain, p);
    if (kind == "speech") return decode_speech(p);
    if (kind == "end") {
      auto src = string_member(p, "source", "");
      if (!src) return src.problem();
      return LoggedEvent{EndLogged{std::move(*src)}};
    }
    if (kind == "question") {
      auto q = question_of(domain, p, "");
      if (!q) return q.problem();
      return LoggedEvent{QuestionLogged{std::move(*q)}};
    }
    if (kind == "instruction") {
      auto i = instruction_of(domain, p, "");
      if (!i) return i.problem();
      return LoggedEvent{InstructionLogged{std::move(*i)}};
    }
    return decode_belief(domain, std::move(p));
  } catch (const std::exception& ex) {
    return Problem{errc::internal, std::string("the event could not be decoded: ") + ex.what()};
  }
}

// ---- the event object ----

json event_json(std::int64_t seq, std::int64_t time_ms, std::string_view kind, std::string_view payload_text) {
  json data;
  try {
    data = json::parse(payload_text.begin(), payload_text.end(), nullptr, /*allow_exceptions=*/false);
  } catch (const json::exception&) {
    data = nullptr;
  }
  json j{{"seq", seq}, {"time", time_ms}, {"kind", kind}};
  if (data.is_object()) {
    if (auto it = data.find("id"); it != data.end()) {
      if (!it->is_null()) j["id"] = *it;
      data.erase(it);
    }
    j["data"] = std::move(data);
  } else {
    j["data"] = nullptr;
  }
  return j;
}

std::string event_text(std::int64_t seq, std::int64_t time_ms, std::string_view kind, std::string_view payload_text) {
  return event_json(seq, time_ms, kind, payload_text).dump(-1, ' ', false, json::error_handler_t::replace);
}

}  // namespace d4gr::api
