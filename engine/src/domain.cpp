#include "d4gr/domain.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>

#include "d4gr/scenario.hpp"

namespace d4gr {

bool Condition::allows(ValueId v) const {
  return std::binary_search(allowed.begin(), allowed.end(), v);
}

std::optional<ValueId> Attribute::find_value(std::string_view value) const {
  for (std::size_t i = 0; i < values.size(); ++i)
    if (values[i] == value) return static_cast<ValueId>(i);
  return std::nullopt;
}

const Condition* Step::condition_on(AttributeId a) const {
  for (const auto& c : precondition)
    if (c.attribute == a) return &c;
  return nullptr;
}

const Effect* Step::effect_on(AttributeId a) const {
  for (const auto& e : effect)
    if (e.attribute == a) return &e;
  return nullptr;
}

std::optional<std::int32_t> Branch::slot_of(TaskId task) const {
  for (std::size_t i = 0; i < subtasks.size(); ++i)
    if (subtasks[i].task == task) return static_cast<std::int32_t>(i);
  return std::nullopt;
}

const std::string& Domain::task_name(TaskId t) const {
  return is_step(t) ? steps[t].name : methods[method_of_task(t)].name;
}

const std::string& Domain::task_text(TaskId t) const {
  return is_step(t) ? steps[t].text : methods[method_of_task(t)].text;
}

std::optional<AttributeId> Domain::find_attribute(std::string_view id) const {
  for (std::size_t i = 0; i < attributes.size(); ++i)
    if (attributes[i].id == id) return static_cast<AttributeId>(i);
  return std::nullopt;
}

std::optional<StepId> Domain::find_step(std::string_view n) const {
  for (std::size_t i = 0; i < steps.size(); ++i)
    if (steps[i].name == n) return static_cast<StepId>(i);
  return std::nullopt;
}

std::optional<MethodId> Domain::find_method(std::string_view n) const {
  for (std::size_t i = 0; i < methods.size(); ++i)
    if (methods[i].name == n) return static_cast<MethodId>(i);
  return std::nullopt;
}

std::optional<TaskId> Domain::find_task(std::string_view n) const {
  if (auto s = find_step(n)) return *s;
  if (auto m = find_method(n)) return task_of_method(*m);
  return std::nullopt;
}

void Domain::finalize() {
  goals.clear();
  for (std::size_t m = 0; m < methods.size(); ++m)
    if (methods[m].goal) goals.push_back(static_cast<MethodId>(m));

  parents.assign(static_cast<std::size_t>(task_count()), {});
  for (std::size_t m = 0; m < methods.size(); ++m) {
    for (const auto& branch : methods[m].branches) {
      for (const auto& sub : branch.subtasks) {
        if (sub.task < 0 || sub.task >= task_count()) continue;
        auto& p = parents[static_cast<std::size_t>(sub.task)];
        if (std::find(p.begin(), p.end(), static_cast<MethodId>(m)) == p.end())
          p.push_back(static_cast<MethodId>(m));
      }
    }
  }
  // Derive each subtask's successors from the ordering constraints.
  for (auto& method : methods) {
    for (auto& branch : method.branches) {
      for (auto& sub : branch.subtasks) sub.before.clear();
      for (std::size_t i = 0; i < branch.subtasks.size(); ++i)
        for (auto a : branch.subtasks[i].after)
          if (a >= 0 && static_cast<std::size_t>(a) < branch.subtasks.size())
            branch.subtasks[static_cast<std::size_t>(a)].before.push_back(static_cast<std::int32_t>(i));
    }
  }
  value_offset.assign(attributes.size(), 0);
  value_count = 0;
  for (std::size_t a = 0; a < attributes.size(); ++a) {
    value_offset[a] = value_count;
    value_count += static_cast<std::int32_t>(attributes[a].values.size());
  }
}

namespace {

std::string method_path(std::size_t m) { return "/methods/" + std::to_string(m); }

bool probability_ok(double p) { return std::isfinite(p) && p >= 0.0 && p <= 1.0; }

void check_conditions(const Domain& d, const std::vector<Condition>& conditions, const std::string& path,
                      std::vector<DomainProblem>& out) {
  for (const auto& c : conditions) {
    if (c.attribute < 0 || static_cast<std::size_t>(c.attribute) >= d.attributes.size()) {
      out.push_back({path, "refers to an attribute that does not exist"});
      continue;
    }
    const auto& attr = d.attributes[static_cast<std::size_t>(c.attribute)];
    if (c.allowed.empty()) out.push_back({path + "/" + attr.id, "allows no value at all"});
    for (auto v : c.allowed)
      if (v < 0 || static_cast<std::size_t>(v) >= attr.values.size())
        out.push_back({path + "/" + attr.id, "requires a value that " + attr.id + " does not have"});
  }
}

}  // namespace

std::vector<DomainProblem> validate(const Domain& d) {
  std::vector<DomainProblem> out;
  if (d.attributes.empty()) out.push_back({"/objects", "the domain has no attributes"});
  if (d.steps.empty()) out.push_back({"/steps", "the domain has no steps"});
  if (!(d.default_reliability > 0.5 && d.default_reliability <= 1.0))
    out.push_back({"/default_reliability", "must be in (0.5, 1]"});

  for (std::size_t a = 0; a < d.attributes.size(); ++a) {
    const auto& attr = d.attributes[a];
    const std::string path = "/attributes/" + attr.id;
    if (attr.values.empty()) {
      out.push_back({path + "/values", attr.id + " has no values"});
      continue;
    }
    if (attr.initial_belief.size() != attr.values.size()) {
      out.push_back({path + "/belief", "needs one probability per value"});
    } else {
      double sum = 0.0;
      bool ok = true;
      for (double p : attr.initial_belief) {
        ok = ok && probability_ok(p);
        sum += p;
      }
      if (!ok) out.push_back({path + "/belief", "has a probability outside [0, 1]"});
      else if (std::fabs(sum - 1.0) > 1e-6)
        out.push_back({path + "/belief", "sums to " + std::to_string(sum) + ", not 1"});
    }
    if (attr.initial_true < 0 || static_cast<std::size_t>(attr.initial_true) >= attr.values.size())
      out.push_back({path + "/true", "is not one of the attribute's values"});
    if (attr.has_sensor) {
      if (!attr.nominal_sensor && !(attr.fixed_reliability >= 0.5 && attr.fixed_reliability <= 1.0))
        out.push_back({path + "/sensor/reliability", "must be in [0.5, 1]"});
      if (attr.initial_reading < 0 || static_cast<std::size_t>(attr.initial_reading) >= attr.values.size())
        out.push_back({path + "/sensor/initial_reading", "is not one of the attribute's values"});
    }
  }

  for (std::size_t s = 0; s < d.steps.size(); ++s) {
    const auto& step = d.steps[s];
    const std::string path = "/steps/" + std::to_string(s);
    if (step.effect.empty()) out.push_back({path + "/effect", "step " + step.name + " has no effect"});
    check_conditions(d, step.precondition, path + "/precondition", out);
    for (const auto& e : step.effect) {
      if (e.attribute < 0 || static_cast<std::size_t>(e.attribute) >= d.attributes.size()) {
        out.push_back({path + "/effect", "refers to an attribute that does not exist"});
      } else if (e.value < 0 ||
                 static_cast<std::size_t>(e.value) >= d.attributes[static_cast<std::size_t>(e.attribute)].values.size()) {
        out.push_back({path + "/effect", "sets a value the attribute does not have"});
      }
    }
  }

  const TaskId tasks = d.task_count();
  bool any_goal = false;
  for (std::size_t m = 0; m < d.methods.size(); ++m) {
    const auto& method = d.methods[m];
    const std::string path = method_path(m);
    any_goal = any_goal || method.goal;
    if (method.branches.empty())
      out.push_back({path + "/branches", (method.goal ? "goal " : "method ") + method.name + " has no decomposition"});
    if (method.goal && method.start_steps.empty())
      out.push_back({path + "/start_steps", "goal " + method.name + " has no start steps"});
    if (!method.goal && !method.start_steps.empty())
      out.push_back({path + "/start_steps", method.name + " is not a goal but lists start steps"});
    for (auto s : method.start_steps)
      if (s < 0 || s >= d.step_count()) out.push_back({path + "/start_steps", "names an unknown step"});
    for (std::size_t b = 0; b < method.branches.size(); ++b) {
      const auto& branch = method.branches[b];
      const std::string bpath = path + "/branches/" + std::to_string(b);
      check_conditions(d, branch.precondition, bpath + "/precondition", out);
      if (branch.subtasks.empty()) out.push_back({bpath + "/subtasks", "branch has no subtasks"});
      const auto n = branch.subtasks.size();
      for (std::size_t i = 0; i < n; ++i) {
        const auto& sub = branch.subtasks[i];
        if (sub.task < 0 || sub.task >= tasks)
          out.push_back({bpath + "/subtasks/" + std::to_string(i) + "/task", "names an unknown task"});
        for (auto a : sub.after)
          if (a < 0 || static_cast<std::size_t>(a) >= n || static_cast<std::size_t>(a) == i)
            out.push_back({bpath + "/subtasks/" + std::to_string(i) + "/after", "names a task that is not a sibling"});
      }
      // Ordering cycle: depth-first search over the `after` relation.
      std::vector<int> mark(n, 0);
      bool cycle = false;
      std::function<void(std::size_t)> visit = [&](std::size_t i) {
        if (cycle) return;
        mark[i] = 1;
        for (auto a : branch.subtasks[i].after) {
          if (a < 0 || static_cast<std::size_t>(a) >= n) continue;
          if (mark[static_cast<std::size_t>(a)] == 1) cycle = true;
          else if (mark[static_cast<std::size_t>(a)] == 0) visit(static_cast<std::size_t>(a));
        }
        mark[i] = 2;
      };
      for (std::size_t i = 0; i < n && !cycle; ++i)
        if (mark[i] == 0) visit(i);
      if (cycle) out.push_back({bpath + "/subtasks", "the ordering constraints form a cycle"});
    }
  }
  if (!any_goal) out.push_back({"/methods", "no method is a goal"});
  if (std::count_if(d.methods.begin(), d.methods.end(), [](const Method& m) { return m.goal; }) > 64)
    out.push_back({"/methods", "a domain may have at most 64 goals"});
  if (!out.empty()) return out;

  // Recursion: a method reaching itself through its subtasks.
  const auto method_count = d.methods.size();
  std::vector<int> state(method_count, 0);
  std::vector<bool> reported(method_count, false);
  std::function<void(std::size_t)> visit = [&](std::size_t m) {
    state[m] = 1;
    for (const auto& branch : d.methods[m].branches) {
      for (const auto& sub : branch.subtasks) {
        if (d.is_step(sub.task)) continue;
        const auto child = static_cast<std::size_t>(d.method_of_task(sub.task));
        if (state[child] == 1) {
          if (!reported[child]) {
            out.push_back({method_path(child), "method " + d.methods[child].name + " refers to itself through its subtasks"});
            reported[child] = true;
          }
        } else if (state[child] == 0) {
          visit(child);
        }
      }
    }
    state[m] = 2;
  };
  for (std::size_t m = 0; m < method_count; ++m)
    if (state[m] == 0) visit(m);

  // Goals must not be subtasks (a root has no parents), and every method must be
  // reachable from some goal, or it could never be recognised.
  if (out.empty() && d.parents.size() == static_cast<std::size_t>(tasks)) {
    std::vector<bool> reached(method_count, false);
    std::function<void(std::size_t)> reach = [&](std::size_t m) {
      if (reached[m]) return;
      reached[m] = true;
      for (const auto& branch : d.methods[m].branches)
        for (const auto& sub : branch.subtasks)
          if (!d.is_step(sub.task)) reach(static_cast<std::size_t>(d.method_of_task(sub.task)));
    };
    for (std::size_t m = 0; m < method_count; ++m) {
      if (!d.methods[m].goal) continue;
      if (!d.parents[static_cast<std::size_t>(d.task_of_method(static_cast<MethodId>(m)))].empty())
        out.push_back({method_path(m), "goal " + d.methods[m].name + " is also used as a subtask"});
      reach(m);
    }
    for (std::size_t m = 0; m < method_count; ++m)
      if (!reached[m]) out.push_back({method_path(m), "method " + d.methods[m].name + " is not reachable from any goal"});
  }
  return out;
}

std::string_view to_string(Category c) {
  switch (c) {
    case Category::single_goal_correct_steps: return "single_goal_correct_steps";
    case Category::multiple_goals_correct_steps: return "multiple_goals_correct_steps";
    case Category::single_goal_wrong_steps: return "single_goal_wrong_steps";
    case Category::multiple_goals_wrong_steps: return "multiple_goals_wrong_steps";
  }
  return "unknown";
}

std::optional<Category> category_from_string(std::string_view s) {
  for (auto c : {Category::single_goal_correct_steps, Category::multiple_goals_correct_steps,
                 Category::single_goal_wrong_steps, Category::multiple_goals_wrong_steps})
    if (to_string(c) == s) return c;
  return std::nullopt;
}

}  // namespace d4gr
