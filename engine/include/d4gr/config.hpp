// Every constant of the recognition engine, in one value. Named presets:
//   standard() - the default ("default"): the paper's recognizer with the
//                rules of docs/engine.md that make it independent of the
//                reliability setting and robust to missed sensor updates.
//   paper()    - the settings of the D4GR paper's code (lineage F/B of
//                algorithm.md): threshold 0.76, normalised step posterior,
//                belief update weighted by the posterior. It reproduces the
//                research code's per-step outputs (tests/engine/traces).
//   wang2017() - Wang & Hoey 2017 (lineage W): threshold 0.75, unnormalised
//                posterior, belief update weighted by the prior, repairs only
//                above a 0.7 score, sensors below 0.8 reported as bad.
// Defects of the research code that the port fixes unconditionally (no
// switch): the part-1 indexing bug (B1), shared task networks under repair
// (B4; the reference traces copy them too), division by zero with nothing
// pending (B10), process exit on a bad sensor (B9, reported instead).
#pragma once

#include <optional>
#include <string_view>

namespace d4gr {

enum class Initialisation {
  goal_prior,  // each goal 1/G, split over its start steps (W, B, F)
  uniform,     // every distinct start step alike (P)
};

enum class WrongStepTest {
  threshold,           // otherHappen above wrong_step_threshold (the research code)
  unexplained_reading, // a reported value that no likely, applicable candidate step produces
};

struct RecognitionConfig {
  WrongStepTest wrong_step_test = WrongStepTest::threshold;
  double wrong_step_threshold = 0.76;   // otherHappen above this: a wrong step
  double explained_share = 0.1;        // unexplained_reading: prior share the producing candidates must reach
  double explained_precondition = 0.01; // unexplained_reading: belief a candidate's precondition must reach
  double delete_trigger = 0.001;        // explanations at or below are pruned
  double nothing_probability = 1e-5;    // epsilon of "nothing happened" in the world update
  double cond_satisfy = 1.0;            // transition probability when a step applies
  double cond_not_satisfy = 0.0;        // ... when it does not
  Initialisation initialisation = Initialisation::goal_prior;
  bool normalise_posterior = true;      // F/B normalise the step posterior; W does not
  bool world_update_from_prior = false; // W weights the world update by the prior
  std::optional<double> repair_threshold;  // W applies a repair only above 0.7
  double bad_sensor_below = 0.5;        // reliability below this: a bad sensor
  bool ignore_half_reliability = false; // W: 0.5 marks a missing sensor, never bad
  bool likelihood_odds = false;         // step likelihood H / N instead of H / (H + N) (§2.5)
  double likelihood_fallback = 0.001;   // LR when H + N = 0 (the delete trigger in F)
  // Bottom-up trees from a step s reach only goals that list s among their
  // start_steps: the research code climbs each step's declared parents, which
  // is this rule on its data (pick_up_blockT starts ROTE, not TONE mid-word).
  bool start_goals_only = true;
  // §2.13 step 3: a net is recomputed (and proposes its repair map) whenever
  // any of its steps is affected, also when the affected node is already
  // incomplete. false: only nets where a complete node was undone.
  bool repair_incomplete_nodes = true;
  // §2.13 step 6 sets the belief to {value: score, other: 1 - score}; true:
  // mix score * value with (1 - score) * the current belief instead.
  bool repair_mixes_belief = false;
  // A step with no reading at all continues the explanations' pending steps
  // and starts no goal (§2.4 without the start-step term).
  bool silent_step_continues = false;
  // When a step starts a goal in an explanation, that explanation is also kept
  // unexpanded with this weight (the step was a mistake, e.g. repeated).
  // 0: the research code's all-or-nothing choice.
  double mistake_probability = 0.0;
  // Likelihoods treat every sensor as missing at least this often (0: a
  // reliability of 1 is taken at its word, as in the research code).
  double sensor_miss_floor = 0.0;
  int max_explanations = 0;             // keep only the most probable K after a step (0: all);
                                        // the planner caps its simulated beliefs with it

  static RecognitionConfig paper() { return {}; }
  // The default: the paper's recognizer with the fixes measured in
  // docs/engine.md (calibrated wrong-step test, recovery from missed updates).
  static RecognitionConfig standard() {
    RecognitionConfig c;
    c.wrong_step_test = WrongStepTest::unexplained_reading;
    c.likelihood_odds = true;
    c.repair_mixes_belief = true;
    c.silent_step_continues = true;
    c.mistake_probability = 0.02;
    c.sensor_miss_floor = 1e-3;
    return c;
  }
  static RecognitionConfig wang2017() {
    RecognitionConfig c;
    c.wrong_step_threshold = 0.75;
    c.normalise_posterior = false;
    c.world_update_from_prior = true;
    c.repair_threshold = 0.7;
    c.bad_sensor_below = 0.8;
    c.ignore_half_reliability = true;
    return c;
  }
  // By name: "default" (standard()), "paper", "wang2017"; nullopt if unknown.
  static std::optional<RecognitionConfig> preset(std::string_view name) {
    if (name == "default") return standard();
    if (name == "paper") return paper();
    if (name == "wang2017") return wang2017();
    return std::nullopt;
  }
};

}  // namespace d4gr
