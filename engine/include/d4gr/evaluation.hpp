// The paper's evaluation (algorithm.md §6): run a policy through a scenario in
// the seeded simulator, trial after trial, and score every step.
//
// Per step t, after the step (and any question and answer) is processed:
//   goal correct  <=> the top-1 goal (argmax of the goal masses, ties in domain
//                     order) is one of the scenario's acceptable goals; steps
//                     whose acceptable set is empty (undetermined) are not scored;
//   plan correct  <=> the predicted next step (argmax of the next-step masses;
//                     when they are all zero, the belief's expected steps) is
//                     one of the acceptable next steps; an empty set (the end)
//                     accepts anything.
// Reward is the RewardTable of the decision against the truth (Σ γ^t r_t),
// the same truth for every policy: a step needs help when the scenario labels
// it a mistake or a sensor missed one of its effects (the simulator knows).
// The world's noise depends only on (seed, case, reliability, trial), so every
// policy sees the same sensor misses, as in the paper's code.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "d4gr/scenario.hpp"
#include "d4gr/session.hpp"
#include "d4gr/simulator.hpp"

namespace d4gr {

// One trial's counts: the unit the report's bootstrap resamples.
struct TrialResult {
  int goal_scored = 0, goal_correct = 0, plan_scored = 0, plan_correct = 0;
  int steps = 0, questions = 0;
  int needs_help_steps = 0;       // steps that needed help (the truth)
  int questions_needed = 0;       // questions asked at such steps (= such steps with a question)
  double reward = 0.0;            // Σ γ^t r_t
};

struct CaseResult {
  std::string domain;
  PolicyKind policy = PolicyKind::htn;
  double reliability = 0.0;
  Category category = Category::single_goal_correct_steps;
  int case_number = 0;
  int trials = 0;
  int steps = 0;                    // steps per trial
  double goal_accuracy = 0.0;       // over scored steps of all trials
  double plan_accuracy = 0.0;
  double question_frequency = 0.0;  // questions / steps
  double cumulative_reward = 0.0;   // mean over trials of Σ γ^t r_t
  double runtime_ms_per_step = 0.0;
  double needs_help_steps = 0.0;    // mean per trial
  std::optional<double> question_precision;  // questions at steps that needed help / questions; none without questions
  std::optional<double> question_recall;     // steps that needed help with a question / such steps; none without such steps
  std::optional<double> ask_rate;   // random_ask's rate
  std::vector<TrialResult> trial_results;
};

// One (trial, step) of a run, as the recognizer saw it: for --trace.
struct TraceStep {
  int trial = 0;
  int t = 0;                               // 0-based step index in the scenario
  StepId step = 0;                         // the true step
  std::vector<SensorReading> readings;     // what the sensors reported
  std::vector<double> goals;               // indexed like Domain::goals, not normalised
  std::vector<double> next;                // indexed by StepId
  double other_happen = 0.0;
  std::size_t explanations = 0;
  bool wrong_step = false;                 // the wrong-step path ran
  bool restarted = false;                  // no explanation survived
  Decision decision;                       // dialogue policies: wait / ask / inform
  std::optional<Answer> answer;            // the simulated person's answer to the question
};

struct EvalSettings {
  SessionConfig session;            // policy is overridden per run
  int trials = 20;
  std::uint64_t seed = 1;
  double answer_error_rate = 0.0;   // the simulated person's mistakes when answering
  double discount = 0.95;           // for the cumulative reward
  NoiseMode noise = NoiseMode::random;  // scripted: the scenario's `missed` lists
  std::function<void(const TraceStep&)> on_step;  // called after every scored step, if set
};

// Milliseconds from some fixed origin; passed in so the engine reads no clock.
using Clock = std::function<double()>;

CaseResult evaluate_case(const std::shared_ptr<const Domain>& domain, const Scenario& scenario, PolicyKind policy,
                         double reliability, const EvalSettings& settings, const Clock& clock);

// Seed of trial `trial` of (case, reliability): identical for every policy.
std::uint64_t trial_seed(std::uint64_t seed, int case_number, double reliability, int trial);

}  // namespace d4gr
