#include "d4gr/api/messages.hpp"

#include "d4gr/api/event_log.hpp"

#include "json_error.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace d4gr::api {

using nlohmann::json;

namespace {

std::string_view type_name(const json& j) {
  switch (j.type()) {
    case json::value_t::null: return "null";
    case json::value_t::object: return "an object";
    case json::value_t::array: return "an array";
    case json::value_t::string: return "a string";
    case json::value_t::boolean: return "a boolean";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned: return "an integer";
    case json::value_t::number_float: return "a number";
    default: return "a value";
  }
}

Problem wrong_type(const std::string& field, std::string_view expected, const json& got) {
  std::string name = field.empty() ? std::string("the body") : field;
  return {errc::wrong_type, name + " must be " + std::string(expected) + ", not " + std::string(type_name(got)), field};
}

// The first member of `obj` not in `allowed`, as a problem.
std::optional<Problem> check_members(const json& obj, std::initializer_list<std::string_view> allowed,
                                     std::span<const std::string_view> extra = {}) {
  for (auto it = obj.begin(); it != obj.end(); ++it) {
    const std::string& k = it.key();
    if (std::find(allowed.begin(), allowed.end(), k) != allowed.end()) continue;
    if (std::find(extra.begin(), extra.end(), k) != extra.end()) continue;
    std::string list;
    for (auto a : allowed) {
      if (!list.empty()) list += ", ";
      list += a;
    }
    return Problem{errc::unknown_field, "unknown member \"" + k + "\" (allowed: " + list + ")", pointer_append("", k)};
  }
  return std::nullopt;
}

// Depth of the deepest array/object, scanning the text (strings skipped), so a
// hostile document is refused before the recursive parser sees it.
int max_depth_of(std::string_view text, int limit) {
  int depth = 0, worst = 0;
  bool in_string = false, escaped = false;
  for (char c : text) {
    if (in_string) {
      if (escaped) escaped = false;
      else if (c == '\\') escaped = true;
      else if (c == '"') in_string = false;
      continue;
    }
    if (c == '"') in_string = true;
    else if (c == '[' || c == '{') {
      worst = std::max(worst, ++depth);
      if (worst > limit) return worst;
    } else if (c == ']' || c == '}') --depth;
  }
  return worst;
}

std::optional<Problem> check_strings(const json& j, const std::string& path, std::size_t max) {
  if (j.is_string()) {
    if (j.get_ref<const std::string&>().size() > max)
      return Problem{errc::string_too_long,
                     (path.empty() ? std::string("the body") : path) + " is longer than " + std::to_string(max) + " bytes",
                     path};
  } else if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it) {
      std::string p = pointer_append(path, it.key());
      if (it.key().size() > max)
        return Problem{errc::string_too_long, "a member name is longer than " + std::to_string(max) + " bytes", path};
      if (auto pr = check_strings(it.value(), p, max)) return pr;
    }
  } else if (j.is_array()) {
    for (std::size_t i = 0; i < j.size(); ++i)
      if (auto pr = check_strings(j[i], pointer_append(path, i), max)) return pr;
  }
  return std::nullopt;
}

std::string method_name(const Domain& d, MethodId m) { return d.methods[static_cast<std::size_t>(m)].name; }

double round_prob(double p) { return p; }  // probabilities are sent exactly (round-trip doubles)

}  // namespace

Result<json> parse_document(std::string_view text, const JsonLimits& limits) {
  if (text.empty()) return Problem{errc::malformed_json, "the body is empty; a JSON object is required"};
  if (max_depth_of(text, limits.max_depth) > limits.max_depth)
    return Problem{errc::json_too_deep, "the document nests deeper than " + std::to_string(limits.max_depth) + " levels"};
  json j;
  try {
    j = json::parse(text.begin(), text.end());
  } catch (const json::exception& e) {  // parse_error, and out_of_range for 1e400
    return Problem{errc::malformed_json, detail::json_error_detail(e)};
  }
  if (auto p = check_strings(j, "", limits.max_string)) return *p;
  return j;
}

// The limits are not consulted: user ids follow rules.hpp, the same for every
// endpoint (the parameter stays so that callers need not change).
Result<CreateSession> parse_create_session(const json& body, const JsonLimits& /*limits*/) {
  if (!body.is_object()) return wrong_type("", "an object", body);
  if (auto p = check_members(body, {"user_id", "domain", "policy", "seed", "sensor_reliability"})) return *p;
  CreateSession out;
  if (auto it = body.find("user_id"); it != body.end()) {
    if (!it->is_string()) return wrong_type("/user_id", "a string", *it);
    const auto& s = it->get_ref<const std::string&>();
    if (!valid_user_id(s)) return Problem{errc::invalid_value, "/user_id must be " + std::string(kUserIdRule), "/user_id"};
    out.user_id = s;
  }
  auto dom = body.find("domain");
  if (dom == body.end()) return Problem{errc::missing_field, "/domain is required", "/domain"};
  if (!dom->is_string()) return wrong_type("/domain", "a string", *dom);
  out.domain = dom->get<std::string>();
  if (out.domain.empty()) return Problem{errc::invalid_value, "/domain must not be empty", "/domain"};
  if (auto it = body.find("policy"); it != body.end()) {
    if (!it->is_string()) return wrong_type("/policy", "a string", *it);
    auto p = policy_from_string(it->get_ref<const std::string&>());
    // random_ask and ask_when_needed are the evaluation's controls (the latter needs the simulator's truth).
    if (p && (*p == PolicyKind::random_ask || *p == PolicyKind::ask_when_needed)) p.reset();
    if (!p)
      return Problem{errc::invalid_value,
                     "/policy \"" + it->get<std::string>() + "\" is not one of d4gr, htn, always_ask, greedy", "/policy"};
    out.policy = *p;
  }
  if (auto it = body.find("seed"); it != body.end()) {
    if (it->is_number_unsigned()) {
      auto v = it->get<std::uint64_t>();
      if (v > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()))
        return Problem{errc::invalid_value, "/seed must be below 2^63", "/seed"};
      out.seed = v;
    } else if (it->is_number_integer()) {
      return Problem{errc::invalid_value, "/seed must not be negative", "/seed"};
    } else {
      return wrong_type("/seed", "a non-negative integer", *it);
    }
  }
  if (auto it = body.find("sensor_reliability"); it != body.end()) {
    if (!it->is_number()) return wrong_type("/sensor_reliability", "a number", *it);
    double r = it->get<double>();
    if (!valid_sensor_reliability(r))
      return Problem{errc::invalid_value, "/sensor_reliability must be in " + std::string(kSensorReliabilityRule),
                     "/sensor_reliability"};
    out.sensor_reliability = r;
  }
  return out;
}

std::string_view to_string(TokenScope scope) noexcept {
  switch (scope) {
    case TokenScope::admin: return "admin";
    case TokenScope::device: return "device";
    case TokenScope::caregiver: return "caregiver";
  }
  return "device";
}

Result<CreateToken> parse_create_token(const json& body, const JsonLimits& limits) {
  if (!body.is_object()) return wrong_type("", "an object", body);
  if (auto p = check_members(body, {"scope", "user_ids", "label"})) return *p;
  CreateToken out;
  auto sc = body.find("scope");
  if (sc == body.end()) return Problem{errc::missing_field, "/scope is required", "/scope"};
  if (!sc->is_string()) return wrong_type("/scope", "a string", *sc);
  const auto& scope = sc->get_ref<const std::string&>();
  if (scope == "admin") out.scope = TokenScope::admin;
  else if (scope == "device") out.scope = TokenScope::device;
  else if (scope == "caregiver") out.scope = TokenScope::caregiver;
  else return Problem{errc::invalid_value, "/scope must be admin, device or caregiver", "/scope"};
  if (auto it = body.find("user_ids"); it != body.end()) {
    if (!it->is_array()) return wrong_type("/user_ids", "an array of user ids", *it);
    if (it->size() > limits.max_token_users)
      return Problem{errc::invalid_value, "/user_ids may list at most " + std::to_string(limits.max_token_users) + " users",
                     "/user_ids"};
    for (std::size_t i = 0; i < it->size(); ++i) {
      const json& u = (*it)[i];
      const std::string field = pointer_append("/user_ids", i);
      if (!u.is_string()) return wrong_type(field, "a string (a user id)", u);
      // The value is not quoted: the rule says what is wrong, the pointer where.
      if (!valid_user_id(u.get_ref<const std::string&>()))
        return Problem{errc::invalid_value, field + " must be " + std::string(kUserIdRule), field};
      out.user_ids.push_back(u.get<std::string>());
    }
  }
  if (out.scope == TokenScope::admin && !out.user_ids.empty())
    return Problem{errc::invalid_value, "an admin token has no users", "/user_ids"};
  if (out.scope == TokenScope::device && out.user_ids.size() != 1)
    return Problem{errc::invalid_value, "a device token has exactly one user", "/user_ids"};
  if (auto it = body.find("label"); it != body.end()) {
    if (!it->is_string()) return wrong_type("/label", "a string", *it);
    if (it->get_ref<const std::string&>().size() > kMaxTokenLabelLength)
      return Problem{errc::string_too_long, "/label is longer than " + std::to_string(kMaxTokenLabelLength) + " bytes",
                     "/label"};
    out.label = it->get<std::string>();
  }
  return out;
}

Result<SensorEvent> parse_sensor_event(const json& body, const Domain& domain,
                                       std::span<const std::string_view> allowed_extra) {
  if (!body.is_object()) return wrong_type("", "an object", body);
  if (auto p = check_members(body, {"readings", "time"}, allowed_extra)) return *p;
  SensorEvent out;
  auto rd = body.find("readings");
  if (rd == body.end()) return Problem{errc::missing_field, "/readings is required", "/readings"};
  if (!rd->is_object()) return wrong_type("/readings", "an object of sensor name to value", *rd);
  if (rd->empty()) return Problem{errc::invalid_value, "/readings must name at least one sensor", "/readings"};
  for (auto it = rd->begin(); it != rd->end(); ++it) {
    const std::string field = pointer_append("/readings", it.key());
    auto a = domain.find_attribute(it.key());
    if (!a)
      return Problem{errc::unknown_sensor, "domain \"" + domain.name + "\" has no sensor \"" + it.key() + "\"", field};
    const Attribute& attr = domain.attributes[static_cast<std::size_t>(*a)];
    if (!attr.has_sensor)
      return Problem{errc::unknown_sensor,
                     "\"" + it.key() + "\" is an attribute of domain \"" + domain.name + "\" that no sensor watches",
                     field};
    if (!it.value().is_string()) return wrong_type(field, "a string (one of the sensor's values)", it.value());
    auto v = attr.find_value(it.value().get_ref<const std::string&>());
    if (!v) {
      std::string list;
      for (const auto& s : attr.values) list += (list.empty() ? "" : ", ") + s;
      return Problem{errc::unknown_sensor_value,
                     "sensor \"" + it.key() + "\" has no value \"" + it.value().get<std::string>() + "\" (values: " +
                         list + ")",
                     field};
    }
    out.readings.push_back({*a, *v});
  }
  std::sort(out.readings.begin(), out.readings.end(),
            [](const SensorReading& x, const SensorReading& y) { return x.attribute < y.attribute; });
  if (auto it = body.find("time"); it != body.end() && !it->is_null()) {
    if (it->is_number_unsigned()) {
      auto v = it->get<std::uint64_t>();
      if (v > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max()))
        return Problem{errc::invalid_value, "/time is out of range", "/time"};
      out.time_ms = static_cast<std::int64_t>(v);
    } else if (it->is_number_integer()) {
      return Problem{errc::invalid_value, "/time must not be negative", "/time"};
    } else {
      return wrong_type("/time", "an integer (milliseconds since the Unix epoch)", *it);
    }
  }
  return out;
}

Result<Speech> parse_speech(const json& body, const JsonLimits& limits, std::span<const std::string_view> allowed_extra) {
  if (!body.is_object()) return wrong_type("", "an object", body);
  if (auto p = check_members(body, {"text"}, allowed_extra)) return *p;
  auto it = body.find("text");
  if (it == body.end()) return Problem{errc::missing_field, "/text is required", "/text"};
  if (!it->is_string()) return wrong_type("/text", "a string", *it);
  Speech out{it->get<std::string>()};
  if (out.text.size() > limits.max_speech)
    return Problem{errc::string_too_long, "/text is longer than " + std::to_string(limits.max_speech) + " bytes", "/text"};
  return out;
}

Result<Envelope> parse_envelope(const json& frame, const JsonLimits& limits) {
  if (!frame.is_object()) return wrong_type("", "an object with a \"type\"", frame);
  Envelope out;
  if (auto it = frame.find("id"); it != frame.end() && !it->is_null()) {
    if (it->is_string()) {
      if (it->get_ref<const std::string&>().size() > limits.max_id)
        return Problem{errc::string_too_long, "/id is longer than " + std::to_string(limits.max_id) + " bytes", "/id"};
    } else if (!it->is_number_integer()) {
      return wrong_type("/id", "a string or an integer", *it);
    }
    out.id = *it;
  }
  auto t = frame.find("type");
  if (t == frame.end()) return Problem{errc::missing_field, "/type is required", "/type"};
  if (!t->is_string()) return wrong_type("/type", "a string", *t);
  out.type = t->get<std::string>();
  if (out.type != "sensor" && out.type != "speech" && out.type != "ping")
    return Problem{errc::unknown_message_type, "/type \"" + out.type + "\" is not one of sensor, speech, ping", "/type"};
  return out;
}

// ---- serialisation ----

json readings_json(const Domain& domain, std::span<const SensorReading> readings) {
  json j = json::object();
  for (const auto& r : readings) {
    const auto& a = domain.attributes[static_cast<std::size_t>(r.attribute)];
    j[a.id] = a.values[static_cast<std::size_t>(r.value)];
  }
  return j;
}

json question_json(const Domain& domain, const Question& q) {
  return {{"step", domain.steps[static_cast<std::size_t>(q.step)].name}, {"text", q.text}};
}

json instruction_json(const Domain& domain, const Instruction& i) {
  return {{"step", domain.steps[static_cast<std::size_t>(i.step)].name},
          {"text", i.text},
          {"probability", round_prob(i.probability)}};
}

json decision_json(const Domain& domain, const Decision& decision) {
  json j{{"kind", to_string(decision.kind)}};
  if (decision.question) j["question"] = question_json(domain, *decision.question);
  if (decision.instruction) j["instruction"] = instruction_json(domain, *decision.instruction);
  return j;
}

double entropy_bits(std::span<const double> weights) {
  double total = 0.0;
  for (double w : weights)
    if (w > 0.0) total += w;
  if (!(total > 0.0)) return 0.0;
  double h = 0.0;
  for (double w : weights) {
    if (!(w > 0.0)) continue;
    const double p = w / total;
    h -= p * std::log2(p);
  }
  return h == 0.0 ? 0.0 : h;  // no -0
}

namespace {

// Indices of the positive weights, heaviest first (ties: index order).
std::vector<std::size_t> ranked(std::span<const double> w) {
  std::vector<std::size_t> idx;
  for (std::size_t i = 0; i < w.size(); ++i)
    if (w[i] > 0.0) idx.push_back(i);
  std::stable_sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) { return w[a] > w[b]; });
  return idx;
}

double sum_of(std::span<const double> w) {
  double s = 0.0;
  for (double x : w)
    if (x > 0.0) s += x;
  return s;
}

}  // namespace

json belief_json(const Session& session, const StepInference* last, bool with_world, std::size_t max_next_steps) {
  const Domain& d = session.domain();
  const Recognizer& r = session.belief();
  const StepSummary& s = r.summary();
  json j;
  j["step"] = session.step_index();

  // Goals: every goal, normalised, most likely first.
  {
    const double total = sum_of(s.goal_probability);
    json goals = json::array();
    std::vector<std::size_t> order(d.goals.size());
    std::iota(order.begin(), order.end(), std::size_t{0});
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
      const double pa = a < s.goal_probability.size() ? s.goal_probability[a] : 0.0;
      const double pb = b < s.goal_probability.size() ? s.goal_probability[b] : 0.0;
      return pa > pb;
    });
    for (std::size_t gi : order) {
      const MethodId m = d.goals[gi];
      const double p = gi < s.goal_probability.size() && total > 0.0 ? s.goal_probability[gi] / total : 0.0;
      goals.push_back({{"goal", method_name(d, m)}, {"text", d.methods[static_cast<std::size_t>(m)].text}, {"probability", p}});
    }
    j["goals"] = std::move(goals);
    j["entropy"] = entropy_bits(s.goal_probability);
  }

  // The current step: the posterior over the latest event's candidates.
  if (last) {
    json cands = json::array();
    for (std::size_t k : ranked(last->posterior)) {
      const StepId st = last->candidates[k];
      cands.push_back({{"step", d.steps[static_cast<std::size_t>(st)].name},
                       {"text", d.steps[static_cast<std::size_t>(st)].text},
                       {"probability", last->posterior[k]}});
    }
    j["current_step"] = {{"candidates", std::move(cands)},
                         {"other_happen", last->other_happen},
                         {"wrong_step_suspected", last->wrong_step_suspected}};
  } else {
    j["current_step"] = nullptr;
  }

  // The next step, normalised, most likely first.
  {
    const double total = sum_of(s.next_step_probability);
    json next = json::array();
    for (std::size_t k : ranked(s.next_step_probability)) {
      if (next.size() >= max_next_steps) break;
      next.push_back({{"step", d.steps[k].name}, {"text", d.steps[k].text}, {"probability", s.next_step_probability[k] / total}});
    }
    j["next_steps"] = std::move(next);
  }

  // Goals held finished (issue 9): reported as done rather than vanishing at 0 %.
  {
    json done = json::array();
    for (const auto& f : session.finished_goals()) {
      const MethodId m = d.goals[static_cast<std::size_t>(f.goal)];
      done.push_back({{"goal", method_name(d, m)},
                      {"text", d.methods[static_cast<std::size_t>(m)].text},
                      {"step", f.step_index},
                      {"finished_by", f.finished_by >= 0 ? json(d.steps[static_cast<std::size_t>(f.finished_by)].name) : json(nullptr)},
                      {"probability", f.probability}});
    }
    j["finished_goals"] = std::move(done);
  }
  j["explanation_count"] = s.explanation_count;
  j["wrong_step_handled"] = s.wrong_step_handled;
  j["restarted"] = s.restarted;
  json bad = json::array();
  for (AttributeId a : s.bad_sensors) bad.push_back(d.attributes[static_cast<std::size_t>(a)].id);
  j["bad_sensors"] = std::move(bad);
  if (auto q = session.open_question()) j["open_question"] = question_json(d, *q);
  else j["open_question"] = nullptr;

  if (with_world) j["world"] = world_json(session);
  return j;
}

json world_json(const Session& session) {
  const Domain& d = session.domain();
  const Recognizer& r = session.belief();
  json world = json::object();
  for (std::size_t a = 0; a < d.attributes.size(); ++a) {
    const auto& attr = d.attributes[a];
    auto m = r.marginal(static_cast<AttributeId>(a));
    json vals = json::object();
    for (std::size_t v = 0; v < attr.values.size() && v < m.size(); ++v) vals[attr.values[v]] = m[v];
    world[attr.id] = std::move(vals);
  }
  return world;
}

std::string splice_object(const json& extra, std::string_view object_text) {
  std::string head = extra.dump();  // "{...}"
  if (extra.empty()) return std::string(object_text);
  std::string_view body = object_text.size() >= 2 ? object_text.substr(1) : std::string_view("}");
  head.pop_back();  // drop '}'
  if (body != "}") head.push_back(',');
  head.append(body);
  return head;
}

json next_instruction_json(const Session& session, std::size_t max_count) {
  const Domain& d = session.domain();
  const StepSummary& s = session.belief().summary();
  json j;
  const int g = s.top_goal();
  if (g >= 0 && static_cast<std::size_t>(g) < d.goals.size()) {
    const MethodId m = d.goals[static_cast<std::size_t>(g)];
    const double total = sum_of(s.goal_probability);
    j["goal"] = {{"goal", method_name(d, m)},
                 {"text", d.methods[static_cast<std::size_t>(m)].text},
                 {"probability", total > 0.0 ? s.goal_probability[static_cast<std::size_t>(g)] / total : 0.0}};
  } else {
    j["goal"] = nullptr;
  }
  json arr = json::array();
  for (const auto& i : session.next_instructions(max_count)) arr.push_back(instruction_json(d, i));
  j["instructions"] = std::move(arr);
  return j;
}

json history_page_json(std::string_view session_id, std::span<const HistoryItem> items, bool has_more) {
  json events = json::array();
  for (const auto& it : items) {
    events.push_back(event_json(it.seq, it.time_ms, it.kind, it.payload));
  }
  json j{{"session_id", session_id}, {"events", std::move(events)}, {"has_more", has_more}};
  j["next_after"] = items.empty() ? nlohmann::json(nullptr) : nlohmann::json(items.back().seq);
  return j;
}

}  // namespace d4gr::api
