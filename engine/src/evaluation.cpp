#include "d4gr/evaluation.hpp"

#include <algorithm>
#include <cmath>

#include "d4gr/simulator.hpp"

namespace d4gr {

namespace {

std::uint64_t mix(std::uint64_t h, std::uint64_t v) {
  h ^= v + 0x9e3779b97f4a7c15ULL + (h << 6) + (h >> 2);
  return h * 0xff51afd7ed558ccdULL;
}

bool contains(const std::vector<std::int32_t>& v, std::int32_t x) { return std::find(v.begin(), v.end(), x) != v.end(); }

StepId predicted_next(const Recognizer& belief) {
  const StepId s = belief.summary().predicted_next_step();
  if (s >= 0) return s;
  const auto expected = belief.expected_next_steps();
  const auto it = std::max_element(expected.begin(), expected.end());
  return (it == expected.end() || *it <= 0.0) ? -1 : static_cast<StepId>(it - expected.begin());
}

}  // namespace

std::uint64_t trial_seed(std::uint64_t seed, int case_number, double reliability, int trial) {
  std::uint64_t h = mix(seed, static_cast<std::uint64_t>(case_number));
  h = mix(h, static_cast<std::uint64_t>(std::llround(reliability * 1e6)));
  return mix(h, static_cast<std::uint64_t>(trial));
}

CaseResult evaluate_case(const std::shared_ptr<const Domain>& domain, const Scenario& scenario, PolicyKind policy,
                         double reliability, const EvalSettings& settings, const Clock& clock) {
  CaseResult out;
  out.domain = domain->name;
  out.policy = policy;
  out.reliability = reliability;
  out.category = scenario.category;
  out.case_number = scenario.case_number;
  out.trials = settings.trials;
  out.steps = static_cast<int>(scenario.steps.size());

  // A scenario's first sensor readings replace the domain's (a recorded run).
  std::shared_ptr<const Domain> world_domain = domain;
  if (!scenario.initial_readings.empty()) {
    auto copy = std::make_shared<Domain>(*domain);
    for (const auto& ir : scenario.initial_readings)
      copy->attributes[static_cast<std::size_t>(ir.attribute)].initial_reading = ir.value;
    world_domain = std::move(copy);
  }

  long questions = 0, steps = 0, needs_help = 0, questions_needed = 0;
  long goal_scored = 0, goal_correct = 0, plan_scored = 0, plan_correct = 0;
  double reward_total = 0.0, time_total = 0.0;
  for (int trial = 1; trial <= settings.trials; ++trial) {
    const std::uint64_t seed = trial_seed(settings.seed, scenario.case_number, reliability, trial);
    SessionConfig config = settings.session;
    config.policy = policy;
    config.sensor_reliability = reliability;
    Session session(world_domain, config, seed);
    World world(world_domain, reliability, seed ^ 0x5bd1e995ULL, settings.noise);
    Rng person(seed ^ 0xc2b2ae35ULL);
    double discount = 1.0;
    TrialResult t;
    int index = 0;
    for (const auto& truth : scenario.steps) {
      const auto readings = world.execute(truth.step, truth.missed);
      // The truth of every policy: the label and the simulator's noise, never a belief.
      const Oracle oracle{truth.step, truth.wrong, !world.missed_last()};
      const double start = clock();
      const StepOutcome step = session.observe(readings, std::nullopt, oracle);
      const bool asked = step.decision.kind == DecisionKind::ask && step.decision.question;
      std::optional<Answer> answered;
      if (asked) {
        ++t.questions;
        answered = simulated_answer(step.decision.question->step, truth.step, settings.answer_error_rate, person);
        session.answer(*answered);
        if (session.open_question())  // an unclear answer re-asks; the simulated person never is unclear
          session.answer(simulated_answer(session.open_question()->step, truth.step, settings.answer_error_rate, person));
      }
      time_total += clock() - start;
      if (oracle.needs_help()) {
        ++t.needs_help_steps;
        if (asked) ++t.questions_needed;
      }
      t.reward += discount * step.reward;
      discount *= settings.discount;
      ++t.steps;

      const auto& summary = session.belief().summary();
      if (!truth.goals.empty()) {
        ++t.goal_scored;
        const int g = summary.top_goal();
        if (g >= 0 && contains(truth.goals, domain->goals[static_cast<std::size_t>(g)])) ++t.goal_correct;
      }
      ++t.plan_scored;
      if (truth.next.empty() || contains(truth.next, predicted_next(session.belief()))) ++t.plan_correct;
      if (settings.on_step)
        settings.on_step(TraceStep{trial, index, truth.step, readings, summary.goal_probability,
                                   summary.next_step_probability, step.inference.other_happen, summary.explanation_count,
                                   summary.wrong_step_handled, summary.restarted, step.decision, answered});
      ++index;
    }
    goal_scored += t.goal_scored, goal_correct += t.goal_correct, plan_scored += t.plan_scored;
    plan_correct += t.plan_correct, questions += t.questions, steps += t.steps;
    needs_help += t.needs_help_steps, questions_needed += t.questions_needed, reward_total += t.reward;
    out.trial_results.push_back(t);
  }
  auto ratio = [](long a, long b) { return static_cast<double>(a) / static_cast<double>(b); };
  out.goal_accuracy = goal_scored > 0 ? ratio(goal_correct, goal_scored) : 1.0;
  out.plan_accuracy = plan_scored > 0 ? ratio(plan_correct, plan_scored) : 1.0;
  out.question_frequency = steps > 0 ? ratio(questions, steps) : 0.0;
  out.cumulative_reward = settings.trials > 0 ? reward_total / settings.trials : 0.0;
  out.runtime_ms_per_step = steps > 0 ? time_total / static_cast<double>(steps) : 0.0;
  out.needs_help_steps = settings.trials > 0 ? static_cast<double>(needs_help) / settings.trials : 0.0;
  if (questions > 0) out.question_precision = ratio(questions_needed, questions);
  if (needs_help > 0) out.question_recall = ratio(questions_needed, needs_help);
  if (policy == PolicyKind::random_ask) out.ask_rate = settings.session.ask_rate;
  return out;
}

}  // namespace d4gr
