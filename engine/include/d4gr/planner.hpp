// The D4GR decision: after each observed step, wait or ask "Did you just x?".
//
// The D4GR model (algorithm.md §4, paper "Technical Approach") as a
// generative model for POUCT. A state is sampled from the recognition belief
// only — the planner never sees the simulator's true goal or future steps:
//   - one explanation drawn in proportion to its probability (its goals and
//     expected steps), a world state drawn from the marginals, and the step the
//     person just took: from the step posterior when the sensors explain it,
//     otherwise (mass otherHappen) an expected step whose sensors missed (from
//     the prior) or, with `mistake_share`, a step outside the plan;
//   - actions: wait, or ask about the k-th most expected step (k < max_questions);
//   - observation: the answer, yes with `answer_accuracy` when asked about the
//     true step and no with `answer_accuracy` otherwise (the paper's table);
//     no answer when waiting;
//   - transition: the answer is folded into the simulated belief exactly as a
//     real session would, the step is completed, then the person takes a next
//     step drawn from the belief's pending steps (a random step with
//     probability `mistake_probability`), and each effect is sensed with the
//     sensor's reliability.
// Reward (RewardTable, default the paper's final code, §4.6): a step is
// "wrong" when the true step was not expected or otherHappen passes the
// threshold; +5 for asking about the true step then, -5 for asking about
// another step, -5 for waiting through it, -10 for asking when all is well,
// 0 for waiting when all is well.
//
// Weak spots: the value of a question comes mostly from its immediate reward;
// the future effect (a repaired belief) is estimated from few samples at the
// paper's 6 simulations. The parameter that matters most is `simulations`.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "d4gr/dialogue.hpp"
#include "d4gr/recognizer.hpp"
#include "d4gr/rng.hpp"

namespace d4gr {

struct RewardTable {
  double ask_true_when_wrong = 5.0;
  double ask_other_when_wrong = -5.0;
  double wait_when_wrong = -5.0;
  double ask_when_fine = -10.0;
  double wait_when_fine = 0.0;
  double reward(bool wrong, bool asked, bool asked_true_step) const {
    if (wrong) return asked ? (asked_true_step ? ask_true_when_wrong : ask_other_when_wrong) : wait_when_wrong;
    return asked ? ask_when_fine : wait_when_fine;
  }
};

struct PlannerConfig {
  int simulations = 200;                   // per decision (chosen by the budget sweep, docs/results.md)
  std::optional<double> time_budget_ms;    // optional wall-clock cap (makes runs timing dependent)
  int max_depth = 19;
  double exploration = 1.0;                // UCB1 constant c
  double discount = 0.95;
  int max_questions = 3;                   // candidate questions: the k most expected steps
  double mistake_probability = 0.05;       // person takes a random step
  double mistake_share = 0.3;              // of the otherHappen mass: a real mistake
  double answer_accuracy = 0.99;           // the paper's language table
  int belief_explanations = 1;             // explanations sampled into a simulated belief
  int simulated_explanation_cap = 4;       // most probable explanations a simulated belief keeps per step
};

struct PlanResult {
  Decision decision;
  std::vector<double> action_values;  // root Q: [wait, ask rank 0, ask rank 1, ...]
  std::vector<int> action_visits;
  int simulations = 0;
};

// The candidate questions of a step: its candidates ranked by pending-set
// mass, then prior (most expected first; ties in domain order), at most
// `max_questions`.
std::vector<StepId> ranked_questions(const StepInference& inference, int max_questions);

// Folds an answer (or none) into the belief and completes the held step
// (algorithm.md §4.3 steps 7–8, with the fixes of §9.3 D4): "yes" while a
// wrong step is suspected takes the person's word that `asked` happened — its
// effects are folded into the readings and the step is inferred again;
// "no" while a wrong step is suspected runs the wrong-step repair.
void complete_step(Recognizer& belief, const StepInference& inference, std::optional<Answer> answer, StepId asked,
                   const AnswerModel& model);

PlanResult plan_d4gr(const Recognizer& belief, const StepInference& inference, const PlannerConfig& config,
                     const RewardTable& reward, const AnswerModel& answers, Rng& rng);

}  // namespace d4gr
