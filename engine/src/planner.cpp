#include "d4gr/planner.hpp"

#include <algorithm>
#include <cmath>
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

// What the belief says about the step just taken: the joint of (explanation,
// step) given the readings — the explanation's weight for the step (its
// pending share, or the share an unstarted goal's start step gets in the
// prior, §2.4) times how well the step explains the readings — or, with the
// mistake probability, a step the explanation did not expect. From it: the
// chance the step needs help (a mistake or a missed sensor update) and, per
// step s, the chance it needs help and was s — the only thing a question
// about s can earn on (+5 against -5 for waiting; -10 when all is well).
struct StepOdds {
  double need = 0.0;                   // P(needs help)
  std::vector<double> need_and;        // per StepId: P(needs help, the step was s)
  std::vector<StepId> questions;       // the steps worth asking about, best first
  // Expected immediate reward of asking about s, and of waiting.
  double ask_reward(const RewardTable& t, StepId s) const {
    const double hit = need_and[idx(s)];
    return t.ask_true_when_wrong * hit + t.ask_other_when_wrong * (need - hit) + t.ask_when_fine * (1.0 - need);
  }
  double wait_reward(const RewardTable& t) const { return t.wait_when_wrong * need + t.wait_when_fine * (1.0 - need); }
};

struct JointEntry {
  std::size_t explanation = 0;
  StepId step = -1;  // -1: a mistake
  bool missed = false;
};

StepOdds step_odds(const Recognizer& belief, const StepInference& inference, const PlannerConfig& config, bool surprised_before,
                   std::vector<JointEntry>* joint = nullptr, std::vector<double>* joint_weights = nullptr,
                   std::vector<double>* mistake_weights = nullptr) {
  const Domain& d = belief.domain();
  const std::size_t n = d.steps.size();
  StepOdds out;
  out.need_and.assign(n, 0.0);
  std::vector<double> likelihood(n, 0.0);
  std::vector<char> missed(n, 0);
  double likelihood_sum = 0.0;
  for (std::size_t s = 0; s < n; ++s) {
    bool m = false;
    likelihood[s] = readings_likelihood(belief, static_cast<StepId>(s), inference.notification, config.spurious_reading_probability, &m);
    missed[s] = m;
    likelihood_sum += likelihood[s];
  }
  const double mistake_likelihood = likelihood_sum / static_cast<double>(n);
  const double mu = config.mistake_probability;
  double total = 0.0, mistakes = 0.0;
  auto add = [&](std::size_t e, StepId s, double w) {
    const double weight = (1.0 - mu) * w * likelihood[idx(s)];
    total += weight;
    if (missed[idx(s)]) out.need_and[idx(s)] += weight;
    if (joint) joint->push_back({e, s, missed[idx(s)] != 0}), joint_weights->push_back(weight);
  };
  const auto& explanations = belief.explanations();
  for (std::size_t e = 0; e < explanations.size(); ++e) {
    const Explanation& x = explanations[e];
    for (const auto& p : x.pending) add(e, p.step, p.weight);
    for (std::size_t g = 0; g < d.goals.size(); ++g) {
      // A goal this explanation finished is not begun again (never ask about a finished task).
      if ((x.ongoing | x.finished) & (std::uint64_t{1} << g)) continue;
      const auto& starts = d.methods[idx(d.goals[g])].start_steps;
      for (auto s : starts) add(e, s, x.probability / static_cast<double>(x.pending.size() + starts.size()));
    }
    const double w = mu * x.probability * mistake_likelihood;
    mistakes += w;
    if (joint) joint->push_back({e, -1, true}), joint_weights->push_back(w);
  }
  total += mistakes;
  if (mistake_weights) *mistake_weights = likelihood;
  if (!(total > 0.0)) return out;
  // A mistake was some step, in proportion to how well it explains the readings.
  // A belief that has lost track (no goal has mass, or it was already
  // surprised by the previous step and nobody set it right) cannot tell the
  // person's mistake from its own: an unexpected step is then taken to be the
  // belief's error, and only a missed sensor update counts as needing help.
  const bool lost_track = belief.summary().top_goal() < 0 || surprised_before;
  for (std::size_t s = 0; s < n; ++s) {
    if (likelihood_sum > 0.0 && !lost_track) out.need_and[s] += mistakes * likelihood[s] / likelihood_sum;
    out.need_and[s] /= total;
    out.need += out.need_and[s];
  }
  // Only a step that may have needed help is worth a question; ties: domain order.
  std::vector<StepId> order;
  for (std::size_t s = 0; s < n; ++s)
    if (out.need_and[s] > 0.0) order.push_back(static_cast<StepId>(s));
  std::stable_sort(order.begin(), order.end(), [&](StepId a, StepId b) { return out.need_and[idx(a)] > out.need_and[idx(b)]; });
  if (order.size() > idx(config.max_questions)) order.resize(idx(config.max_questions));
  out.questions = std::move(order);
  return out;
}

struct D4grState {
  Recognizer belief;
  StepInference inference;
  StepOdds odds;
  StepId true_step = -1;
  bool surprised_before = false;
};

class D4grModel {
 public:
  using State = D4grState;

  D4grModel(const Recognizer& root, const StepInference& inference, const PlannerConfig& config, const RewardTable& reward,
            const AnswerModel& answers, bool surprised_before)
      : root_(root), inference_(inference), config_(config), reward_(reward), answers_(answers) {
    odds_ = step_odds(root, inference, config, surprised_before, &joint_, &joint_weights_, &mistake_weights_);
  }

  const StepOdds& odds() const { return odds_; }
  void keep_root_questions(std::vector<StepId> questions) { odds_.questions = std::move(questions); }
  int action_count() const { return 1 + static_cast<int>(odds_.questions.size()); }

  State sample_root(Rng& rng) const {
    const int j = rng.weighted(joint_weights_);
    const JointEntry h = j < 0 ? JointEntry{0, -1, true} : joint_[idx(j)];
    State s{root_.explanations().empty() ? root_ : root_.restricted_to(h.explanation), inference_, odds_, h.step};
    s.belief.set_max_explanations(config_.simulated_explanation_cap);
    if (h.step < 0) {
      const int m = rng.weighted(mistake_weights_);
      s.true_step = m < 0 ? -1 : static_cast<StepId>(m);
    }
    return s;
  }

  // The belief's expected reward (not the sampled state's): the rewards of
  // the table are about a latent fact the belief only has odds on, and the
  // sampled fact's ±5 / -10 would drown the differences between actions.
  Outcome step(State& s, int action, Rng& rng) const {
    const Domain& d = root_.domain();
    StepId asked = -1;
    if (action > 0 && idx(action - 1) < s.odds.questions.size()) asked = s.odds.questions[idx(action - 1)];
    Outcome out;
    out.reward = asked >= 0 ? s.odds.ask_reward(reward_, asked) - config_.question_cost : s.odds.wait_reward(reward_);
    std::optional<Answer> answer;
    const double u = rng.uniform();  // drawn for every action, so that actions share the rest of the stream
    if (asked >= 0) {
      const double p_yes = asked == s.true_step ? config_.answer_accuracy : 1.0 - config_.answer_accuracy;
      answer = u < p_yes ? Answer::yes : Answer::no;
      out.observation = *answer == Answer::yes ? 1 : 2;
    }
    complete_step(s.belief, s.inference, answer, asked, answers_);

    // The person's next step: from the belief's expectations, or a mistake.
    const auto expected = s.belief.expected_next_steps();
    const bool any = std::any_of(expected.begin(), expected.end(), [](double p) { return p > 0.0; });
    const StepId next = (!any || rng.uniform() < config_.mistake_probability) ? static_cast<StepId>(rng.below(d.steps.size()))
                                                                               : rng.weighted(expected);
    std::vector<SensorReading> readings;
    for (const auto& e : d.steps[idx(next)].effect) {
      const double r = s.belief.reliability(e.attribute);
      if (r < 0.0) continue;
      if (rng.uniform() < r) readings.push_back({e.attribute, e.value});
    }
    s.surprised_before = s.inference.wrong_step_suspected && asked < 0;
    s.inference = s.belief.infer(readings);
    s.odds = step_odds(s.belief, s.inference, config_, s.surprised_before);
    s.true_step = next;
    return out;
  }

  // Default policy: the myopic best action under the belief.
  int rollout_action(const State& s, Rng&) const { return myopic_action(s.odds); }

  int myopic_action(const StepOdds& odds) const {
    int best = 0;
    double best_reward = odds.wait_reward(reward_);
    for (std::size_t q = 0; q < odds.questions.size(); ++q) {
      const double r = odds.ask_reward(reward_, odds.questions[q]) - config_.question_cost;
      if (r > best_reward) best_reward = r, best = static_cast<int>(q) + 1;
    }
    return best;
  }

 private:
  const Recognizer& root_;
  const StepInference& inference_;
  const PlannerConfig& config_;
  const RewardTable& reward_;
  const AnswerModel& answers_;
  StepOdds odds_;
  std::vector<JointEntry> joint_;
  std::vector<double> joint_weights_;
  std::vector<double> mistake_weights_;  // which step a mistake was, by how well it explains the readings
};

}  // namespace

PlanResult plan_d4gr(const Recognizer& belief, const StepInference& inference, const PlannerConfig& config,
                     const RewardTable& reward, const AnswerModel& answers, Rng& rng, bool surprised_before) {
  PlanResult result;
  D4grModel model(belief, inference, config, reward, answers, surprised_before);
  // A question is worth asking only if its answer would change what the
  // belief predicts: the goal and next-step distributions after "yes" / "no"
  // against those after waiting, weighted by how likely each answer is.
  if (config.min_question_effect > 0.0 && !model.odds().questions.empty() && !inference.candidates.empty()) {
    Recognizer waited = belief;
    waited.complete(inference);
    auto distance = [](const Recognizer& a, const Recognizer& b) {
      auto tv = [](std::vector<double> x, std::vector<double> y) {
        double sx = 0.0, sy = 0.0, d = 0.0;
        for (double v : x) sx += v;
        for (double v : y) sy += v;
        for (std::size_t i = 0; i < x.size() && i < y.size(); ++i)
          d += std::abs((sx > 0.0 ? x[i] / sx : 0.0) - (sy > 0.0 ? y[i] / sy : 0.0));
        return d / 2.0;
      };
      return std::max(tv(a.summary().goal_probability, b.summary().goal_probability),
                      tv(a.summary().next_step_probability, b.summary().next_step_probability));
    };
    std::vector<StepId> kept;
    for (StepId q : model.odds().questions) {
      double p_yes = 0.0;  // P(the step was q) under the joint
      for (std::size_t i = 0; i < inference.candidates.size(); ++i)
        if (inference.candidates[i] == q) p_yes = inference.posterior[i];
      p_yes = std::clamp(std::max(p_yes, model.odds().need_and[idx(q)]), 0.0, 1.0);
      Recognizer yes = belief, no = belief;
      complete_step(yes, inference, Answer::yes, q, answers);
      complete_step(no, inference, Answer::no, q, answers);
      const double effect = p_yes * distance(yes, waited) + (1.0 - p_yes) * distance(no, waited);
      if (effect >= config.min_question_effect) kept.push_back(q);
    }
    model.keep_root_questions(std::move(kept));
  }
  // Nothing to ask about, or a belief that expects nothing at all (no answer
  // could change it: it has lost track, and the question would be noise): wait.
  if (model.odds().questions.empty() || inference.candidates.empty()) return result;
  int action = 0;
  // How far the best question is from waiting in immediate reward: a clear
  // call needs no lookahead.
  double margin = -1e300;
  for (StepId q : model.odds().questions)
    margin = std::max(margin, model.odds().ask_reward(reward, q) - config.question_cost - model.odds().wait_reward(reward));
  if (config.lookahead_samples > 0 && std::abs(margin) <= config.lookahead_margin) {
    // Paired lookahead: every action is tried from the same sampled states
    // with the same random stream, then the one-step decision is followed for
    // `rollout_depth` steps; differences between actions are then due to the
    // actions, not to the sampled futures.
    const int n = model.action_count();
    std::vector<double> value(static_cast<std::size_t>(n), 0.0);
    for (int i = 0; i < config.lookahead_samples; ++i) {
      const std::uint64_t seed = rng();
      Rng draw(seed);
      const D4grState root = model.sample_root(draw);
      for (int a = 0; a < n; ++a) {
        D4grState st = root;
        Rng stream(seed ^ 0x632be59bd9b4e019ULL);
        double total = model.step(st, a, stream).reward, g = config.discount;
        for (int t = 0; t < config.rollout_depth; ++t, g *= config.discount) total += g * model.step(st, model.myopic_action(st.odds), stream).reward;
        value[static_cast<std::size_t>(a)] += total;
      }
    }
    action = static_cast<int>(std::max_element(value.begin(), value.end()) - value.begin());
    for (auto& v : value) v /= config.lookahead_samples;
    result.action_values = value;
  } else if (config.simulations <= 0) {
    action = model.myopic_action(model.odds());  // no search (or a clear call): the best immediate reward
  } else {
    PouctConfig pc;
    pc.simulations = config.simulations;
    pc.time_budget_ms = config.time_budget_ms;
    pc.max_depth = config.max_depth;
    pc.rollout_depth = config.rollout_depth;
    pc.exploration = config.exploration;
    pc.discount = config.discount;
    Pouct<D4grModel> pouct(model, pc);
    action = pouct.plan(rng);
    // The search may keep quiet or change the question, not add one the
    // belief's immediate odds do not support (measured: docs/engine.md).
    if (config.search_only_refines && action > 0 && model.myopic_action(model.odds()) == 0) action = 0;
    result.action_values = pouct.root_values();
    result.action_visits = pouct.root_visits();
    result.simulations = pouct.simulations_run();
  }
  if (action > 0) {
    const StepId s = model.odds().questions[idx(action - 1)];
    result.decision.kind = DecisionKind::ask;
    result.decision.question = Question{s, question_text(belief.domain(), s)};
  }
  return result;
}

}  // namespace d4gr
