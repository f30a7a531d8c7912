#include "d4gr/session.hpp"

#include <algorithm>
#include <map>

namespace d4gr {

namespace {

std::size_t idx(std::int32_t i) { return static_cast<std::size_t>(i); }

// The step the person most likely just did: what the sensors explain, or,
// when a wrong step is suspected, the step the belief expected most.
StepId most_likely_step(const StepInference& inf) {
  if (inf.wrong_step_suspected || inf.candidates.empty()) return inf.most_expected;
  std::size_t best = 0;
  for (std::size_t i = 1; i < inf.candidates.size(); ++i)
    if (inf.posterior[i] > inf.posterior[best]) best = i;
  return inf.candidates[best];
}

Decision ask(const Domain& d, StepId s) {
  Decision dec;
  dec.kind = DecisionKind::ask;
  dec.question = Question{s, question_text(d, s)};
  return dec;
}

}  // namespace

std::string_view to_string(PolicyKind p) {
  switch (p) {
    case PolicyKind::d4gr: return "d4gr";
    case PolicyKind::htn: return "htn";
    case PolicyKind::always_ask: return "always_ask";
    case PolicyKind::greedy: return "greedy";
    case PolicyKind::random_ask: return "random_ask";
    case PolicyKind::ask_when_needed: return "ask_when_needed";
  }
  return "d4gr";
}

std::optional<PolicyKind> policy_from_string(std::string_view s) {
  for (auto p : {PolicyKind::d4gr, PolicyKind::htn, PolicyKind::always_ask, PolicyKind::greedy, PolicyKind::random_ask,
                 PolicyKind::ask_when_needed})
    if (to_string(p) == s) return p;
  return std::nullopt;
}

Session::Session(std::shared_ptr<const Domain> domain, SessionConfig config, std::uint64_t seed)
    : domain_(domain),
      config_(std::move(config)),
      seed_(seed),
      recognizer_(domain, config_.recognition, config_.sensor_reliability.value_or(domain->default_reliability)) {}

StepOutcome Session::observe(std::span<const SensorReading> readings, std::optional<Decision> recorded,
                             std::optional<Oracle> oracle) {
  StepOutcome out;
  if (held_) {
    close_open_question();
    out.closed_unanswered = true;
  }
  out.inference = recognizer_.infer(readings);
  ++step_index_;
  out.decision = recorded ? *recorded : decide(out.inference, oracle);
  if (out.decision.kind == DecisionKind::inform) out.decision.kind = DecisionKind::wait;  // only after a "no"
  const bool asks = out.decision.kind == DecisionKind::ask && out.decision.question;
  // An unexpected step nobody asked about: the belief may have lost track.
  surprised_before_ = out.inference.wrong_step_suspected && !asks;
  if (oracle) {
    const bool wrong = config_.reward.wrong_means == WrongMeans::needs_help
                           ? oracle->needs_help()
                           : (oracle->mistake || out.inference.wrong_step_suspected);
    out.reward = config_.reward.reward(wrong, asks, asks && out.decision.question->step == oracle->true_step);
  }
  if (asks) {
    held_ = out.inference;
    open_question_ = out.decision.question;
    reasks_ = 0;
    out.step_completed = false;
  } else {
    out.decision = Decision{};
    recognizer_.complete(out.inference);
    note_finished_goals(most_likely_step(out.inference));
  }
  return out;
}

bool Session::goal_finished(int goal) const {
  return std::any_of(finished_.begin(), finished_.end(), [&](const FinishedGoal& f) { return f.goal == goal; });
}

// A goal is finished once most of the belief's mass completed it; it stops
// being finished if the belief is revised (e.g. an answer undid the step).
void Session::note_finished_goals(StepId just_done) {
  const auto& p = recognizer_.summary().finished_probability;
  for (std::size_t g = 0; g < p.size(); ++g) {
    auto it = std::find_if(finished_.begin(), finished_.end(), [&](const FinishedGoal& f) { return f.goal == static_cast<int>(g); });
    if (p[g] >= 0.5) {
      if (it == finished_.end()) finished_.push_back({static_cast<int>(g), p[g], step_index_, just_done});
      else it->probability = p[g];
    } else if (it != finished_.end()) {
      finished_.erase(it);
    }
  }
}

Decision Session::decide(const StepInference& inference, const std::optional<Oracle>& oracle) {
  const Domain& d = *domain_;
  switch (config_.policy) {
    case PolicyKind::htn:
      return {};
    case PolicyKind::always_ask:
      return ask(d, oracle ? oracle->true_step : most_likely_step(inference));
    case PolicyKind::greedy:
      if (inference.wrong_step_suspected && !inference.candidates.empty()) return ask(d, inference.most_expected);
      return {};
    case PolicyKind::random_ask: {
      // Its own stream per step (not the planner's), derived like the planner's.
      Rng rng(seed_ ^ 0xd1b54a32d192ed03ULL ^ (0x9e3779b97f4a7c15ULL * static_cast<std::uint64_t>(step_index_)));
      if (!inference.candidates.empty() && rng.uniform() < config_.ask_rate) return ask(d, inference.most_expected);
      return {};
    }
    case PolicyKind::ask_when_needed:
      if (oracle && oracle->needs_help()) return ask(d, oracle->true_step);
      return {};
    case PolicyKind::d4gr: {
      // A stream per step, derived from (seed, step): a session restored by
      // replaying recorded decisions plans its next step exactly as the
      // uninterrupted session would have.
      Rng rng(seed_ ^ (0x9e3779b97f4a7c15ULL * static_cast<std::uint64_t>(step_index_)));
      return plan_d4gr(recognizer_, inference, config_.planner, config_.reward, config_.answer_model, rng, surprised_before_)
          .decision;
    }
  }
  return {};
}

void Session::close_open_question() {
  if (held_) {
    recognizer_.complete(*held_);
    note_finished_goals(most_likely_step(*held_));
  }
  held_.reset();
  open_question_.reset();
  reasks_ = 0;
}

AnswerOutcome Session::answer(std::string_view text) { return answer(classify_answer(text)); }

AnswerOutcome Session::answer(Answer a) {
  AnswerOutcome out;
  out.answer = a;
  if (!held_ || !open_question_) return out;  // recorded and ignored by the caller
  out.applied = true;
  if (a == Answer::unclear) {
    if (reasks_ < config_.max_reasks) {
      ++reasks_;
      out.decision.kind = DecisionKind::ask;
      out.decision.question = open_question_;
      return out;
    }
    close_open_question();
    out.step_completed = true;
    return out;
  }
  const StepId asked = open_question_->step;
  complete_step(recognizer_, *held_, a, asked, config_.answer_model);
  note_finished_goals(a == Answer::yes ? asked : most_likely_step(*held_));
  held_.reset();
  open_question_.reset();
  reasks_ = 0;
  out.step_completed = true;
  if (a == Answer::no) {
    const auto next = next_instructions(1);
    if (!next.empty()) {
      out.decision.kind = DecisionKind::inform;
      out.decision.instruction = next.front();
    }
  }
  return out;
}

std::vector<Instruction> Session::next_instructions(std::size_t max_count) const {
  const Domain& d = *domain_;
  const auto& summary = recognizer_.summary();
  std::vector<double> weight(d.steps.size(), 0.0);
  // The most likely goal that is not finished: never instruct toward a finished task.
  int g = -1;
  for (std::size_t i = 0; i < summary.goal_probability.size(); ++i)
    if (!goal_finished(static_cast<int>(i)) && summary.goal_probability[i] > 0.0 &&
        (g < 0 || summary.goal_probability[i] > summary.goal_probability[idx(g)]))
      g = static_cast<int>(i);
  // Nothing in progress after a finished task: nothing to instruct (not the
  // first step of some other task the person never began).
  if (g < 0 && !finished_.empty()) return {};
  if (g >= 0) {
    const MethodId goal = d.goals[idx(g)];
    for (const auto& e : recognizer_.explanations()) {
      for (const auto& net : e.forest) {
        if (net->goal != goal) continue;
        double factors = 0.0;
        for (const auto& dec : net->decompositions) factors += dec.branch_factor;
        for (const auto& dec : net->decompositions) {
          if (dec.pending.empty()) continue;
          const double share = factors > 0.0 ? dec.branch_factor / factors : 1.0 / static_cast<double>(net->decompositions.size());
          for (auto s : dec.pending) weight[idx(s)] += e.probability * share / static_cast<double>(dec.pending.size());
        }
      }
    }
  }
  if (std::none_of(weight.begin(), weight.end(), [](double w) { return w > 0.0; })) {
    weight = recognizer_.expected_next_steps();
    // ... but not the first steps of a finished goal (which the belief would let start again).
    for (const auto& f : finished_) {
      const auto& starts = d.methods[idx(d.goals[idx(f.goal)])].start_steps;
      bool other = false;  // the step also starts an unfinished goal
      for (auto st : starts) {
        for (std::size_t k = 0; k < d.goals.size() && !other; ++k)
          if (!goal_finished(static_cast<int>(k)) && k != idx(f.goal)) {
            const auto& ks = d.methods[idx(d.goals[k])].start_steps;
            other = std::find(ks.begin(), ks.end(), st) != ks.end();
          }
        if (!other) weight[idx(st)] = 0.0;
        other = false;
      }
    }
  }
  double total = 0.0;
  for (double w : weight) total += w;
  std::vector<Instruction> out;
  for (std::size_t s = 0; s < weight.size(); ++s)
    if (weight[s] > 0.0)
      out.push_back({static_cast<StepId>(s), instruction_text(d, static_cast<StepId>(s)), weight[s] / total});
  std::stable_sort(out.begin(), out.end(), [](const Instruction& a, const Instruction& b) { return a.probability > b.probability; });
  if (out.size() > max_count) out.resize(max_count);
  return out;
}

}  // namespace d4gr
