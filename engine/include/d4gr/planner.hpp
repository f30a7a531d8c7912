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
//   - actions: wait, or ask about the k-th step most likely to have needed help (k < max_questions);
//   - observation: the answer, yes with `answer_accuracy` when asked about the
//     true step and no with `answer_accuracy` otherwise (the paper's table);
//     no answer when waiting;
//   - transition: the answer is folded into the simulated belief exactly as a
//     real session would, the step is completed, then the person takes a next
//     step drawn from the belief's pending steps (a random step with
//     probability `mistake_probability`), and each effect is sensed with the
//     sensor's reliability.
// Reward (RewardTable, the paper's final code's values, §4.6): +5 for asking
// about the true step when the step needed help, -5 for asking about another
// step then, -5 for waiting through it, -10 for asking when all was well, 0
// for waiting when all was well. A step needs help when it was a mistake or a
// sensor missed one of its effects — latent. Every action is credited its
// expected reward under the belief's exact odds (StepOdds in planner.cpp:
// P(needs help) and P(needs help, the step was s) from the joint above), not
// the sampled state's, minus `question_cost` for a question. Questions are
// about the steps most likely to have needed help. A belief that lost track
// (no goal mass, or surprised by the previous, unasked step) takes an
// unexpected step for its own error rather than the person's mistake.
//
// The default is the exact one-step decision — the action with the highest
// expected immediate reward — except at close calls (asking and waiting
// within `lookahead_margin`), where a paired lookahead decides: every action
// is tried from the same `lookahead_samples` sampled states with the same
// random stream, then the one-step decision is followed for `rollout_depth`
// steps. With lookahead_samples = 0 and simulations > 0, POUCT searches the
// same model instead; measured in docs/engine.md, it did not improve on the
// one-step decision.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "d4gr/dialogue.hpp"
#include "d4gr/recognizer.hpp"
#include "d4gr/rng.hpp"

namespace d4gr {

enum class WrongMeans { needs_help, other_happen };

struct RewardTable {
  WrongMeans wrong_means = WrongMeans::needs_help;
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
  int simulations = 0;                     // per decision; 0: the exact one-step decision on the belief's
                                           // expected reward, which measured best (docs/engine.md)
  std::optional<double> time_budget_ms;    // optional wall-clock cap (makes runs timing dependent)
  int max_depth = 19;                      // tree depth (the paper's d)
  int rollout_depth = 4;                   // steps of a leaf rollout (variance control)
  double exploration = 10.0;               // UCB1 constant c, on the scale of the rewards (+5 .. -10)
  double discount = 0.95;
  int max_questions = 3;                   // candidate questions: the k most expected steps
  double mistake_probability = 0.05;       // person takes a random step
  double spurious_reading_probability = 0.01;  // a reading no effect of the step explains
  double answer_accuracy = 0.99;           // the paper's language table
  int simulated_explanation_cap = 4;       // most probable explanations a simulated belief keeps per step
  int lookahead_samples = 8;               // > 0: paired lookahead over sampled states (docs/engine.md) ...
  double lookahead_margin = 1.5;           // ... when the immediate rewards of asking and waiting are this close
  bool search_only_refines = true;         // the search may veto or change a question, not add one
  double question_cost = 4.0;              // planning only: what troubling the person with a question costs
  double min_question_effect = 0.0;        // > 0: a question whose answers move the goal / next-step prediction
                                           // less than this (total variation) is not asked (off: docs/engine.md)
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

// `surprised_before`: the previous step was unexpected and went unasked —
// then an unexpected step is more likely the belief's error than the person's.
PlanResult plan_d4gr(const Recognizer& belief, const StepInference& inference, const PlannerConfig& config,
                     const RewardTable& reward, const AnswerModel& answers, Rng& rng, bool surprised_before = false);

}  // namespace d4gr
