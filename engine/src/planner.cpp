#include "d4gr/planner.hpp"

#include <algorithm>
#include <numeric>
#include <span>

#include "d4gr/pouct.hpp"

namespace d4gr {

namespace {

std::size_t idx(std::int32_t i) { return static_cast<std::size_t>(i); }

bool pending_has(const Explanation& e, StepId s) {
  return std::any_of(e.pending.begin(), e.pending.end(), [&](const PendingStep& p) { return p.step == s; });
}
bool pending_has_other(const Explanation& e, StepId s) {
  return std::any_of(e.pending.begin(), e.pending.end(), [&](const PendingStep& p) { return p.step != s; });
}

}  // namespace

std::vector<StepId> ranked_questions(const StepInference& inference, int max_questions) {
  std::vector<std::size_t> order(inference.candidates.size());
  std::iota(order.begin(), order.end(), 0);
  // Most expected first: pending-set mass (what the belief expected the person
  // to do), then the prior (which also counts unstarted goals' first steps).
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    if (inference.pending_mass[a] != inference.pending_mass[b]) return inference.pending_mass[a] > inference.pending_mass[b];
    return inference.prior[a] > inference.prior[b];
  });
  std::vector<StepId> out;
  for (auto i : order) {
    if (static_cast<int>(out.size()) >= max_questions) break;
    out.push_back(inference.candidates[i]);
  }
  return out;
}

void complete_step(Recognizer& belief, const StepInference& inference, std::optional<Answer> answer, StepId asked,
                   const AnswerModel& model) {
  if (!answer || *answer == Answer::unclear || asked < 0 || asked >= belief.domain().step_count()) {
    belief.complete(inference);
    return;
  }
  Answer used = *answer;
  if (model.flip_when_wrong_step && inference.wrong_step_suspected) used = used == Answer::yes ? Answer::no : Answer::yes;
  // §4.4 on the explanations, for the repair paths (no step is expanded there):
  // explanations consistent with the answer keep more of their mass.
  auto reweight_explanations = [&] {
    belief.scale_explanations([&](const Explanation& e) {
      if (e.pending.empty()) return 1.0;
      const bool consistent = used == Answer::yes ? pending_has(e, asked) : pending_has_other(e, asked);
      return consistent ? model.consistent : model.inconsistent;
    });
  };
  if (*answer == Answer::no && inference.wrong_step_suspected) {
    // Something unexpected happened and it was not the step we thought: a wrong step.
    reweight_explanations();
    belief.complete_as_wrong_step(inference);
    return;
  }
  // A "yes" is taken as the person's word that `asked` happened: its effects
  // are folded into the readings (a missed sensor update is repaired) and the
  // step is inferred again. A "no" leaves the readings, hence the inference, as they were.
  StepInference again = inference;
  if (*answer == Answer::yes) {
    std::vector<SensorReading> readings = inference.notification;
    for (const auto& e : belief.domain().steps[idx(asked)].effect) {
      auto it = std::find_if(readings.begin(), readings.end(), [&](const SensorReading& r) { return r.attribute == e.attribute; });
      if (it != readings.end()) it->value = e.value;
      else readings.push_back({e.attribute, e.value});
    }
    again = belief.infer(readings);
  }
  if (again.wrong_step_suspected) {
    reweight_explanations();
    belief.complete_as_wrong_step(again);
    return;
  }
  // The answer's likelihood, once, on each candidate step (the paper's table).
  // Expansion weighs each explanation by the posterior of the step it grows
  // with, so explanations expecting the confirmed step gain through it; the
  // research code also reweighted the explanations first, counting the answer
  // twice (about 9,800 : 1 instead of 99 : 1).
  double total = 0.0;
  for (std::size_t i = 0; i < again.candidates.size(); ++i) {
    const bool is_asked = again.candidates[i] == asked;
    const bool consistent = (used == Answer::yes) == is_asked;
    again.posterior[i] *= consistent ? model.consistent : model.inconsistent;
    total += again.posterior[i];
  }
  if (belief.config().normalise_posterior && total > 0.0)
    for (auto& p : again.posterior) p /= total;
  belief.complete(again);
}

namespace {

struct D4grState {
  Recognizer belief;
  StepInference inference;
  std::vector<ValueId> world;
  StepId true_step = -1;
  bool expected = true;    // the true step was one the belief expected
  bool needs_help = false; // a mistake, or a missed sensor update
};

// p(readings | step s happened) under the simulator's noise model: each effect
// is reported with its sensor's reliability; a reading no effect explains is spurious.
double readings_likelihood(const Recognizer& belief, StepId s, std::span<const SensorReading> readings, double spurious,
                           bool* missed_any) {
  const Domain& d = belief.domain();
  double p = 1.0;
  bool missed = false;
  const auto& effects = d.steps[idx(s)].effect;
  for (const auto& e : effects) {
    const double r = belief.reliability(e.attribute);
    if (r < 0.0) continue;  // not watched
    const bool sensed = std::any_of(readings.begin(), readings.end(),
                                    [&](const SensorReading& x) { return x.attribute == e.attribute && x.value == e.value; });
    p *= sensed ? r : 1.0 - r;
    missed = missed || !sensed;
  }
  for (const auto& x : readings) {
    const bool explained = std::any_of(effects.begin(), effects.end(),
                                       [&](const Effect& e) { return e.attribute == x.attribute && e.value == x.value; });
    if (!explained) p *= spurious;
  }
  if (missed_any) *missed_any = missed;
  return p;
}

class D4grModel {
 public:
  using State = D4grState;

  D4grModel(const Recognizer& root, const StepInference& inference, const PlannerConfig& config, const RewardTable& reward,
            const AnswerModel& answers)
      : root_(root), inference_(inference), config_(config), reward_(reward), answers_(answers) {
    questions_ = ranked_questions(inference, config.max_questions);
    // The joint of (explanation, step just taken) given the readings: the
    // explanation's weight for the step (its pending share, or the share an
    // unstarted goal's start step gets in the prior, §2.4) times how well the
    // step explains the readings; or, with the mistake probability, a step
    // the explanation did not expect.
    const Domain& d = root.domain();
    std::vector<double> step_likelihood(d.steps.size(), 0.0);
    std::vector<bool> step_missed(d.steps.size(), false);
    double mistake_likelihood = 0.0;
    for (std::size_t s = 0; s < d.steps.size(); ++s) {
      bool missed = false;
      step_likelihood[s] = readings_likelihood(root, static_cast<StepId>(s), inference.notification,
                                               config.spurious_reading_probability, &missed);
      step_missed[s] = missed;
      mistake_likelihood += step_likelihood[s];
      mistake_weights_.push_back(step_likelihood[s]);
    }
    mistake_likelihood /= static_cast<double>(d.steps.size());
    const auto& explanations = root.explanations();
    for (std::size_t e = 0; e < explanations.size(); ++e) {
      const Explanation& x = explanations[e];
      auto add = [&](StepId s, double w) {
        joint_.push_back({e, s, step_missed[idx(s)]});
        joint_weights_.push_back((1.0 - config.mistake_probability) * w * step_likelihood[idx(s)]);
      };
      for (const auto& p : x.pending) add(p.step, p.weight);
      for (std::size_t g = 0; g < d.goals.size(); ++g) {
        if (x.ongoing & (std::uint64_t{1} << g)) continue;
        const auto& starts = d.methods[idx(d.goals[g])].start_steps;
        for (auto s : starts) add(s, x.probability / static_cast<double>(x.pending.size() + starts.size()));
      }
      joint_.push_back({e, -1, true});
      joint_weights_.push_back(config.mistake_probability * x.probability * mistake_likelihood);
    }
  }

  const std::vector<StepId>& questions() const { return questions_; }
  int action_count() const { return 1 + static_cast<int>(questions_.size()); }

  State sample_root(Rng& rng) const {
    const int j = rng.weighted(joint_weights_);
    const Hypothesis h = j < 0 ? Hypothesis{0, -1, true} : joint_[idx(j)];
    State s{root_.explanations().empty() ? root_ : root_.restricted_to(h.explanation), inference_, {}, -1, true, h.missed};
    s.belief.set_max_explanations(config_.simulated_explanation_cap);
    if (h.step < 0) {
      s.expected = false;
      const int m = rng.weighted(mistake_weights_);
      s.true_step = m < 0 ? -1 : static_cast<StepId>(m);
    } else {
      s.true_step = h.step;
    }
    const Domain& d = root_.domain();
    s.world.resize(d.attributes.size());
    for (std::size_t a = 0; a < d.attributes.size(); ++a) {
      const int v = rng.weighted(root_.marginal(static_cast<AttributeId>(a)));
      s.world[a] = v < 0 ? 0 : v;
    }
    if (s.true_step >= 0)
      for (const auto& e : d.steps[idx(s.true_step)].effect) s.world[idx(e.attribute)] = e.value;
    return s;
  }

  Outcome step(State& s, int action, Rng& rng) const {
    const Domain& d = root_.domain();
    StepId asked = -1;
    if (action > 0) {
      const auto ranked = ranked_questions(s.inference, config_.max_questions);
      if (idx(action - 1) < ranked.size()) asked = ranked[idx(action - 1)];
    }
    const bool wrong = reward_.wrong_means == WrongMeans::needs_help ? s.needs_help
                                                                     : (!s.expected || s.inference.wrong_step_suspected);
    Outcome out;
    out.reward = reward_.reward(wrong, action > 0, asked >= 0 && asked == s.true_step);
    std::optional<Answer> answer;
    if (action > 0 && asked >= 0) {
      const double p_yes = (asked >= 0 && asked == s.true_step) ? config_.answer_accuracy : 1.0 - config_.answer_accuracy;
      answer = rng.uniform() < p_yes ? Answer::yes : Answer::no;
      out.observation = *answer == Answer::yes ? 1 : 2;
    }
    complete_step(s.belief, s.inference, answer, asked, answers_);

    // The person's next step: from the belief's expectations, or a mistake.
    const auto expected = s.belief.expected_next_steps();
    const bool any = std::any_of(expected.begin(), expected.end(), [](double p) { return p > 0.0; });
    StepId next;
    if (!any || rng.uniform() < config_.mistake_probability) {
      next = static_cast<StepId>(rng.below(d.steps.size()));
      s.expected = expected[idx(next)] > 0.0;
    } else {
      next = rng.weighted(expected);
      s.expected = true;
    }
    std::vector<SensorReading> readings;
    bool missed = false;
    for (const auto& e : d.steps[idx(next)].effect) {
      s.world[idx(e.attribute)] = e.value;
      const double r = s.belief.reliability(e.attribute);
      if (r < 0.0) continue;
      if (rng.uniform() < r) readings.push_back({e.attribute, e.value});
      else missed = true;
    }
    s.needs_help = !s.expected || missed;
    s.inference = s.belief.infer(readings);
    s.true_step = next;
    return out;
  }

  int rollout_action(const State& s, Rng&) const { return s.inference.wrong_step_suspected ? 1 : 0; }

 private:
  const Recognizer& root_;
  const StepInference& inference_;
  const PlannerConfig& config_;
  const RewardTable& reward_;
  const AnswerModel& answers_;
  struct Hypothesis {
    std::size_t explanation = 0;
    StepId step = -1;  // -1: a mistake
    bool missed = false;
  };
  std::vector<StepId> questions_;
  std::vector<Hypothesis> joint_;
  std::vector<double> joint_weights_;
  std::vector<double> mistake_weights_;  // which step a mistake was, by how well it explains the readings
};

}  // namespace

PlanResult plan_d4gr(const Recognizer& belief, const StepInference& inference, const PlannerConfig& config,
                     const RewardTable& reward, const AnswerModel& answers, Rng& rng) {
  PlanResult result;
  const D4grModel model(belief, inference, config, reward, answers);
  if (model.questions().empty() || config.simulations <= 0) return result;  // nothing to ask about: wait
  PouctConfig pc;
  pc.simulations = config.simulations;
  pc.time_budget_ms = config.time_budget_ms;
  pc.max_depth = config.max_depth;
  pc.rollout_depth = config.rollout_depth;
  pc.exploration = config.exploration;
  pc.discount = config.discount;
  Pouct<D4grModel> pouct(model, pc);
  const int action = pouct.plan(rng);
  result.action_values = pouct.root_values();
  result.action_visits = pouct.root_visits();
  result.simulations = pouct.simulations_run();
  if (action > 0) {
    const StepId s = model.questions()[idx(action - 1)];
    result.decision.kind = DecisionKind::ask;
    result.decision.question = Question{s, question_text(belief.domain(), s)};
  }
  return result;
}

}  // namespace d4gr
