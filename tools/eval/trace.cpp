#include "trace.hpp"

#include <nlohmann/json.hpp>

namespace d4gr::eval {

std::string trace_line(const TraceContext& c, const TraceStep& s) {
  const Domain& d = *c.domain;
  nlohmann::ordered_json line;
  line["domain"] = d.name;
  line["case"] = c.case_number;
  line["policy"] = std::string(to_string(c.policy));
  line["reliability"] = c.reliability;
  line["trial"] = s.trial;
  line["t"] = s.t;
  line["step"] = d.steps[static_cast<std::size_t>(s.step)].name;
  nlohmann::ordered_json readings = nlohmann::ordered_json::object();
  for (const auto& r : s.readings) {
    const auto& attr = d.attributes[static_cast<std::size_t>(r.attribute)];
    readings[attr.id] = attr.values[static_cast<std::size_t>(r.value)];
  }
  line["readings"] = std::move(readings);
  nlohmann::ordered_json goals = nlohmann::ordered_json::object();
  for (std::size_t g = 0; g < d.goals.size() && g < s.goals.size(); ++g)
    goals[d.methods[static_cast<std::size_t>(d.goals[g])].name] = s.goals[g];
  line["goals"] = std::move(goals);
  nlohmann::ordered_json next = nlohmann::ordered_json::object();
  for (std::size_t k = 0; k < s.next.size(); ++k)
    if (s.next[k] > 0.0) next[d.steps[k].name] = s.next[k];
  line["next"] = std::move(next);
  line["other_happen"] = s.other_happen;
  line["explanations"] = s.explanations;
  line["wrong_step"] = s.wrong_step;
  line["restarted"] = s.restarted;
  if (c.policy != PolicyKind::htn) {
    line["decision"] = std::string(to_string(s.decision.kind));
    if (s.decision.question) line["question"] = d.steps[static_cast<std::size_t>(s.decision.question->step)].name;
    if (s.decision.instruction)
      line["instruction"] = d.steps[static_cast<std::size_t>(s.decision.instruction->step)].name;
    if (s.answer) line["answer"] = std::string(to_string(*s.answer));
  }
  return line.dump();
}

}  // namespace d4gr::eval
