// HTN plan and goal recognition over noisy binary sensors (Wang & Hoey 2017,
// as used by the D4GR paper; algorithm.md §2). The Recognizer holds one
// person's belief: the world-state marginals, the last sensor readings and the
// weighted explanations. It is a value: copy it to simulate ahead.
//
// One time step runs in two halves so a dialogue can sit between them:
//   StepInference inference = recognizer.infer(readings);  // §2.4–2.6
//   ... optionally ask the person, scale explanations by the answer ...
//   recognizer.complete(inference);                         // §2.7–2.13
// complete() expands explanations with the observed step (or, when a wrong
// step is suspected, repairs them), updates the world belief, recomputes the
// pending sets and the goal / next-step summary.
#pragma once

#include <memory>
#include <span>
#include <vector>

#include "d4gr/config.hpp"
#include "d4gr/domain.hpp"
#include "d4gr/task_tree.hpp"

namespace d4gr {

struct SensorReading {
  AttributeId attribute = 0;
  ValueId value = 0;
  bool operator==(const SensorReading&) const = default;
};

// What the recogniser believes just happened (first half of a time step).
struct StepInference {
  std::vector<SensorReading> notification;  // the readings of this step
  std::vector<StepId> candidates;           // steps with prior mass, domain order
  std::vector<double> prior;                // per candidate, unnormalised (§2.4)
  std::vector<double> pending_mass;         // per candidate: the pending-set part of the prior
  std::vector<double> likelihood_ratio;     // per candidate (§2.5)
  std::vector<double> posterior;            // per candidate (§2.6)
  double other_happen = 0.0;                // 1 - sum prior * LR
  bool wrong_step_suspected = false;        // by RecognitionConfig::wrong_step_test
  StepId highest_prior = 0;                 // argmax of the prior (research code: highest_action_PS)
  StepId most_expected = 0;                 // argmax of the pending mass (else of the prior): what the belief expected
  double posterior_of(StepId s) const;
  double prior_of(StepId s) const;
};

// Result of a completed time step (second half).
struct StepSummary {
  std::vector<double> goal_probability;  // indexed like Domain::goals (§2.12, not normalised)
  std::vector<double> next_step_probability;  // indexed by StepId
  std::vector<double> finished_probability;   // indexed like Domain::goals: mass of explanations that completed it
  std::size_t explanation_count = 0;
  bool wrong_step_handled = false;        // the exception path of §2.13 ran
  std::vector<AttributeId> bad_sensors;   // reliability below the cut-off (alert)
  bool restarted = false;                 // no explanation survived: belief re-initialised
  // argmax goal (index into Domain::goals; ties: domain order), or -1 if all zero.
  int top_goal() const;
  // argmax next step, or -1 if all zero.
  StepId predicted_next_step() const;
};

class Recognizer {
 public:
  Recognizer(std::shared_ptr<const Domain> domain, RecognitionConfig config, double reliability);

  const Domain& domain() const { return *domain_; }
  const std::shared_ptr<const Domain>& domain_ptr() const { return domain_; }
  const RecognitionConfig& config() const { return config_; }

  // First half of a time step: record the readings, infer the step.
  StepInference infer(std::span<const SensorReading> readings);
  // Re-infer the current step from the current readings (e.g. after the person
  // confirmed a step and its effects were folded into the readings).
  StepInference reinfer(std::vector<SensorReading> notification) const;
  // Second half: expansion (normal) or repair (wrong step suspected).
  void complete(const StepInference& inference);
  // Second half, forcing the wrong-step path (e.g. the person denied the step).
  void complete_as_wrong_step(const StepInference& inference);

  // Multiplies every explanation's probability by factor(explanation) and
  // renormalises (a Bayes update: the answer update, before complete()).
  // Renormalising keeps the absolute delete trigger and the repair scores
  // meaningful after a strong answer. Weights inside pending sets follow.
  template <class F>
  void scale_explanations(F&& factor) {
    double total = 0.0;
    for (auto& e : explanations_) {
      e.probability *= factor(static_cast<const Explanation&>(e));
      total += e.probability;
    }
    for (auto& e : explanations_) {
      if (total > 0.0) e.probability /= total;
      reset_pending_weights(e);
    }
  }

  const std::vector<Explanation>& explanations() const { return explanations_; }
  // A copy holding only explanation `index`, renormalised.
  Recognizer restricted_to(std::size_t index) const;
  // Caps the explanations kept after each later step (see RecognitionConfig).
  void set_max_explanations(int k) { config_.max_explanations = k; }
  const StepSummary& summary() const { return summary_; }

  // World belief and sensors.
  double belief(AttributeId a, ValueId v) const;
  std::span<const double> marginal(AttributeId a) const;
  ValueId reading(AttributeId a) const { return readings_[static_cast<std::size_t>(a)]; }
  double reliability(AttributeId a) const { return reliability_[static_cast<std::size_t>(a)]; }
  double nominal_reliability() const { return nominal_reliability_; }
  // p(reading | true value x) under the symmetric sensor model of §1.6.
  double observation_likelihood(AttributeId a, ValueId x) const;
  // Step weights aggregated over explanations' pending sets (normalised),
  // indexed by StepId: what the belief expects the person to do next.
  std::vector<double> expected_next_steps() const;

  std::size_t approximate_bytes() const;  // memory held by this belief

 private:
  struct BuiltNet {
    MethodId goal_index;  // index into Domain::goals
    TaskNetPtr net;
  };

  Recognizer(const Recognizer& other, std::vector<Explanation> explanations);
  void initialise();
  double likelihood_ratio(StepId s) const;
  std::vector<double> branch_probabilities(MethodId m) const;
  bool condition_holds_belief_product(const std::vector<Condition>& c, double& product) const;
  TaskNet finish_net(MethodId goal, TaskTree tree, double expand_probability, std::vector<StepId> executed) const;
  void update_net(TaskNet& net) const;
  std::vector<BuiltNet> build_bottom_up(StepId s) const;
  void expand(const StepInference& inference);
  void update_world_belief(const StepInference& inference);
  void repair_wrong_step(const StepInference& inference);
  void finish_step();
  void reset_pending_weights(Explanation& e) const;
  int goal_index(MethodId m) const;

  std::shared_ptr<const Domain> domain_;
  RecognitionConfig config_;
  double nominal_reliability_ = 0.9;
  std::vector<double> marginals_;     // flat, Domain::value_offset
  std::vector<ValueId> readings_;     // per attribute
  std::vector<double> reliability_;   // per attribute; negative: no sensor
  std::vector<Explanation> explanations_;
  StepSummary summary_;
  bool wrong_step_handled_ = false;
  std::vector<AttributeId> bad_sensors_;
};

}  // namespace d4gr
