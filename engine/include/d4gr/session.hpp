// One person's D4GR session: the recognition belief, a dialogue policy and the
// open question, if any. Pure and copyable (the planner and tests clone it);
// the server keeps one per user and persists its inputs and outputs.
//
// A time step is one sensor event:
//   StepOutcome out = session.observe(readings);
// The policy then decides to wait or to ask "Did you just <step>?". While a
// question is open the step is held between its two halves (the answer is
// folded into the belief before the step is expanded, algorithm.md §4.3); the
// next sensor event closes it unanswered. An answer:
//   AnswerOutcome a = session.answer("no, I didn't");
// is classified yes / no / unclear; "no" leads to the next instruction.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string_view>
#include <vector>

#include "d4gr/config.hpp"
#include "d4gr/dialogue.hpp"
#include "d4gr/domain.hpp"
#include "d4gr/planner.hpp"
#include "d4gr/recognizer.hpp"
#include "d4gr/rng.hpp"

namespace d4gr {

enum class PolicyKind {
  d4gr,        // POUCT over the D4GR model (the paper's method)
  htn,         // never asks (Wang et al. baseline)
  always_ask,  // asks every step (in simulation: about the true step, the paper's oracle)
  greedy,      // asks about the most expected step whenever a wrong step is suspected
  // Controls of the evaluation (issue 9), not meant for people:
  random_ask,       // asks about the most expected step with probability `ask_rate` (no planning)
  ask_when_needed,  // the oracle upper bound: asks about the true step exactly when the step needs help
};
std::string_view to_string(PolicyKind p);
std::optional<PolicyKind> policy_from_string(std::string_view s);

struct SessionConfig {
  PolicyKind policy = PolicyKind::d4gr;
  RecognitionConfig recognition = RecognitionConfig::standard();
  AnswerModel answer_model = AnswerModel::paper();
  PlannerConfig planner;
  RewardTable reward;
  std::optional<double> sensor_reliability;  // default: the domain's
  int max_reasks = 1;                        // re-ask after an unclear answer, then give up
  double ask_rate = 0.5;                     // random_ask: share of steps with a question
};

struct StepOutcome {
  StepInference inference;
  Decision decision;                   // wait, or ask (question open)
  bool step_completed = true;          // false while the question is open
  bool closed_unanswered = false;      // this event closed the previous question
  double reward = 0.0;                 // reward of the decision (simulation only; 0 without an oracle)
};

struct AnswerOutcome {
  Answer answer = Answer::unclear;
  bool applied = false;                // false: no open question, recorded and ignored
  Decision decision;                   // after "no": inform; after "unclear": ask again; else wait
  bool step_completed = false;
};

// Ground truth a simulator may pass in (never available to the planner). The
// same for every policy: it depends on the scenario and the sensor noise only.
struct Oracle {
  StepId true_step = 0;
  bool mistake = false;     // the scenario labels the step a mistake (outside the person's plan)
  bool sensed_all = true;   // every effect of the true step was reported by its sensor
  // The step needs help: without a question the recogniser goes astray.
  bool needs_help() const { return mistake || !sensed_all; }
};

// A goal the belief holds finished (most of its mass completed the goal's
// last step): reported as done, never asked about or instructed toward.
struct FinishedGoal {
  int goal = 0;                 // index into Domain::goals
  double probability = 0.0;     // mass of the explanations that completed it
  std::int64_t step_index = 0;  // the session step at which it was first held finished
  StepId finished_by = -1;      // the step that finished it (most likely), or -1
};

class Session {
 public:
  Session(std::shared_ptr<const Domain> domain, SessionConfig config, std::uint64_t seed);

  // One time step. `recorded` replays a decision taken earlier (restore from
  // storage) instead of consulting the policy; `oracle` is simulation only.
  StepOutcome observe(std::span<const SensorReading> readings, std::optional<Decision> recorded = std::nullopt,
                      std::optional<Oracle> oracle = std::nullopt);
  AnswerOutcome answer(std::string_view text);
  AnswerOutcome answer(Answer a);

  const Recognizer& belief() const { return recognizer_; }
  const SessionConfig& config() const { return config_; }
  const Domain& domain() const { return recognizer_.domain(); }
  std::optional<Question> open_question() const { return open_question_; }
  std::int64_t step_index() const { return step_index_; }
  std::uint64_t seed() const { return seed_; }

  // Goals held finished, in the order they finished.
  const std::vector<FinishedGoal>& finished_goals() const { return finished_; }
  bool goal_finished(int goal) const;

  // The most likely next steps toward the most likely unfinished goal (best first).
  std::vector<Instruction> next_instructions(std::size_t max_count = 3) const;

 private:
  Decision decide(const StepInference& inference, const std::optional<Oracle>& oracle);
  void close_open_question();
  void finish_with_answer(Answer a);
  void note_finished_goals(StepId just_done);

  std::shared_ptr<const Domain> domain_;
  SessionConfig config_;
  std::uint64_t seed_ = 0;
  Recognizer recognizer_;
  std::optional<StepInference> held_;      // first half of a step awaiting an answer
  std::optional<Question> open_question_;
  int reasks_ = 0;
  std::int64_t step_index_ = 0;
  bool surprised_before_ = false;  // the last step was unexpected and went unasked
  std::vector<FinishedGoal> finished_;
};

}  // namespace d4gr
