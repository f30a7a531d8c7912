// The task domain: objects and their attributes, sensors, primitive steps and
// compound methods (some of which are goals). A Domain is immutable once built
// and shared by every session on it (std::shared_ptr<const Domain>).
//
// Everything is indexed by small integers so the recognition step can work on
// flat arrays: AttributeId indexes attributes(), ValueId indexes an attribute's
// values, StepId indexes steps(), MethodId indexes methods(). A TaskId names
// either a step or a method (steps first, then methods).
//
// Parsing (JSON) lives in api/; this header only knows the model and checks
// its internal consistency (validate()).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace d4gr {

using AttributeId = std::int32_t;
using ValueId = std::int32_t;
using StepId = std::int32_t;
using MethodId = std::int32_t;
using TaskId = std::int32_t;  // [0, step_count) steps, then methods

// One condition of a precondition: the attribute must hold one of `allowed`.
struct Condition {
  AttributeId attribute = 0;
  std::vector<ValueId> allowed;  // sorted, non-empty
  bool allows(ValueId v) const;
};

// One effect of a step: the attribute takes `value`.
struct Effect {
  AttributeId attribute = 0;
  ValueId value = 0;
};

struct Attribute {
  std::string object;  // e.g. "faucet_1"
  std::string name;    // e.g. "state"
  std::string id;      // "faucet_1.state": the sensor name clients use
  std::vector<std::string> values;
  std::vector<double> initial_belief;  // one probability per value, sums to 1
  ValueId initial_true = 0;            // the simulator's initial real value
  // Sensor watching this attribute. nullopt: no sensor (uninformative).
  // nominal_sensor: takes the session's reliability r; otherwise fixed.
  bool has_sensor = true;
  bool nominal_sensor = true;
  double fixed_reliability = 1.0;
  ValueId initial_reading = 0;
  std::optional<ValueId> find_value(std::string_view value) const;
};

struct Step {
  std::string name;  // "turn_on_faucet_1"
  std::string text;  // imperative, reads after "Please" or "Did you just": "turn on the faucet"
  std::vector<Condition> precondition;  // sorted by attribute
  std::vector<Effect> effect;           // sorted by attribute
  const Condition* condition_on(AttributeId a) const;
  const Effect* effect_on(AttributeId a) const;
};

// One child slot of a method branch. `after` lists sibling slots (indices into
// the branch's subtasks) that must be complete first; `before` is its inverse.
struct Subtask {
  TaskId task = 0;
  std::vector<std::int32_t> after;
  std::vector<std::int32_t> before;
};

struct Branch {
  std::vector<Condition> precondition;
  std::vector<Subtask> subtasks;
  std::optional<std::int32_t> slot_of(TaskId task) const;
};

struct Method {
  std::string name;
  std::string text;
  bool goal = false;
  std::vector<StepId> start_steps;  // goals only: steps that may begin it
  std::vector<Branch> branches;
};

// An object of the world, as a person names it ("the faucet").
struct DomainObject {
  std::string name;
  std::string text;
};

class Domain {
 public:
  std::string name;
  std::string title;
  std::int32_t format_version = 1;
  std::vector<std::string> notes;
  double default_reliability = 0.9;

  std::vector<DomainObject> objects;  // document order
  std::vector<Attribute> attributes;
  std::vector<Step> steps;
  std::vector<Method> methods;

  // Derived by finalize(): goals in document order, parents of every task
  // (methods whose branches name it, document order), value offsets.
  std::vector<MethodId> goals;
  std::vector<std::vector<MethodId>> parents;  // indexed by TaskId
  std::vector<std::int32_t> value_offset;      // attribute -> first flat slot
  std::int32_t value_count = 0;                // total flat slots

  std::int32_t step_count() const { return static_cast<std::int32_t>(steps.size()); }
  std::int32_t task_count() const { return step_count() + static_cast<std::int32_t>(methods.size()); }
  bool is_step(TaskId t) const { return t < step_count(); }
  TaskId task_of_method(MethodId m) const { return step_count() + m; }
  MethodId method_of_task(TaskId t) const { return t - step_count(); }
  const std::string& task_name(TaskId t) const;
  const std::string& task_text(TaskId t) const;

  std::optional<AttributeId> find_attribute(std::string_view id) const;
  std::optional<StepId> find_step(std::string_view name) const;
  std::optional<MethodId> find_method(std::string_view name) const;
  std::optional<TaskId> find_task(std::string_view name) const;

  // Fills the derived tables. Call once after the plain fields are set.
  void finalize();
};

// A problem found while checking a domain. `path` is a JSON-pointer-like
// location ("/methods/3/branches/0/subtasks/1") that the api layer maps onto
// the document; `message` is a plain sentence.
struct DomainProblem {
  std::string path;
  std::string message;
};

// Checks what only the whole model can tell: probabilities, recursion through
// subtasks, ordering cycles, goals without decomposition. Returns every
// problem found; an empty list means the domain may be used.
std::vector<DomainProblem> validate(const Domain& domain);

}  // namespace d4gr
