// A scenario: one test case for the simulator and the evaluation. The true
// steps a simulated person executes, with per-step ground truth for scoring.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "d4gr/domain.hpp"

namespace d4gr {

enum class Category {
  single_goal_correct_steps,
  multiple_goals_correct_steps,
  single_goal_wrong_steps,
  multiple_goals_wrong_steps,
};

std::string_view to_string(Category c);
std::optional<Category> category_from_string(std::string_view s);

struct ScenarioStep {
  StepId step = 0;
  bool wrong = false;               // a mistake: outside the person's plan
  std::vector<MethodId> goals;      // acceptable top-1 goals; empty = not scored
  std::vector<StepId> next;         // acceptable next-step predictions; empty = any
  std::vector<AttributeId> missed;  // sensors whose update of this step is not reported (scripted noise)
};

// A sensor's first reading, when it differs from the domain's.
struct InitialReading {
  AttributeId attribute = 0;
  ValueId value = 0;
};

struct Scenario {
  std::string domain;
  int case_number = 0;
  std::string title;
  Category category = Category::single_goal_correct_steps;
  std::vector<MethodId> goals;  // true goals in the order pursued
  std::vector<ScenarioStep> steps;
  std::vector<InitialReading> initial_readings;  // e.g. the research code's faucet sensor reads "on" at first
};

}  // namespace d4gr
