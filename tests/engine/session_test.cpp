// Policies, the answer update and the dialogue flow of an engine Session.
#include <gtest/gtest.h>

#include "d4gr/api/domain_json.hpp"
#include "d4gr/evaluation.hpp"
#include "d4gr/planner.hpp"
#include "d4gr/session.hpp"
#include "d4gr/simulator.hpp"

namespace d4gr {
namespace {

std::shared_ptr<const Domain> load_domain(const std::string& name) {
  auto loaded = api::load_domain_file(D4GR_SOURCE_DIR "/domains/" + name + ".json");
  return std::get<std::shared_ptr<const Domain>>(loaded);
}

std::vector<SensorReading> effects_of(const Domain& d, const char* name) {
  std::vector<SensorReading> out;
  for (const auto& e : d.steps[static_cast<std::size_t>(*d.find_step(name))].effect) out.push_back({e.attribute, e.value});
  return out;
}

SessionConfig with_policy(PolicyKind p) {
  SessionConfig c;
  c.policy = p;
  c.sensor_reliability = 0.9;
  return c;
}

TEST(Policies, HtnNeverAsks) {
  const auto d = load_domain("kitchen");
  Session s(d, with_policy(PolicyKind::htn), 1);
  for (const char* step : {"turn_on_faucet_1", "use_soap", "turn_off_faucet_1"}) {
    const auto out = s.observe(effects_of(*d, step));
    EXPECT_EQ(out.decision.kind, DecisionKind::wait) << step;
    EXPECT_TRUE(out.step_completed);
  }
}

TEST(Policies, AlwaysAskAsksEveryStepAboutTheTrueStepWithAnOracle) {
  const auto d = load_domain("kitchen");
  Session s(d, with_policy(PolicyKind::always_ask), 1);
  for (const char* step : {"turn_on_faucet_1", "use_soap"}) {
    const StepId truth = *d->find_step(step);
    const auto out = s.observe(effects_of(*d, step), std::nullopt, Oracle{truth});
    ASSERT_EQ(out.decision.kind, DecisionKind::ask);
    EXPECT_EQ(out.decision.question->step, truth);
    EXPECT_FALSE(out.step_completed);
    EXPECT_TRUE(s.answer("yes").applied);
  }
}

// Issue 9: a finished goal is reported as done instead of vanishing from the belief.
TEST(FinishedGoals, WashedHandsIsReportedDoneWithItsStep) {
  const auto d = load_domain("kitchen");
  auto config = with_policy(PolicyKind::htn);
  config.sensor_reliability = 1.0;
  Session s(d, config, 1);
  for (const char* step : {"turn_on_faucet_1", "use_soap", "rinse_hand", "turn_off_faucet_1"}) {
    s.observe(effects_of(*d, step));
    EXPECT_TRUE(s.finished_goals().empty()) << step;
  }
  s.observe(effects_of(*d, "dry_hand"));
  ASSERT_EQ(s.finished_goals().size(), 1u);
  const FinishedGoal& f = s.finished_goals().front();
  EXPECT_EQ(d->methods[static_cast<std::size_t>(d->goals[static_cast<std::size_t>(f.goal)])].name, "wash_hand");
  EXPECT_EQ(f.step_index, 5);
  EXPECT_EQ(f.finished_by, *d->find_step("dry_hand"));
  EXPECT_GT(f.probability, 0.5);
  // Never instructed toward the finished task again.
  for (const auto& i : s.next_instructions(3)) EXPECT_NE(i.step, *d->find_step("use_soap"));
}

TEST(Policies, GreedyAsksOnlyWhenAWrongStepIsSuspected) {
  const auto d = load_domain("kitchen");
  Session s(d, with_policy(PolicyKind::greedy), 1);
  EXPECT_EQ(s.observe(effects_of(*d, "turn_on_faucet_1")).decision.kind, DecisionKind::wait);
  EXPECT_EQ(s.observe(effects_of(*d, "use_soap")).decision.kind, DecisionKind::wait);
  // Case 7: the faucet is turned off before rinsing.
  const auto out = s.observe(effects_of(*d, "turn_off_faucet_1"));
  EXPECT_TRUE(out.inference.wrong_step_suspected);
  ASSERT_EQ(out.decision.kind, DecisionKind::ask);
  EXPECT_EQ(out.decision.question->step, *d->find_step("rinse_hand"));  // the step it expected
  EXPECT_EQ(out.decision.question->text, "Did you just rinse your hands?");
}

TEST(Policies, D4grAsksAboutAStepWhoseSensorsMissedAndWaitsWhenAllIsWell) {
  const auto d = load_domain("kitchen");
  auto config = with_policy(PolicyKind::d4gr);
  config.planner.simulations = 400;
  // The paper's recognizer calls a step with no reading a wrong step (the
  // default preset continues the pending steps instead).
  config.recognition = RecognitionConfig::paper();
  Session s(d, config, 3);
  EXPECT_EQ(s.observe(effects_of(*d, "turn_on_faucet_1")).decision.kind, DecisionKind::wait);
  // use_soap happens but its only sensor misses the update: nothing explains the step.
  const auto out = s.observe({});
  EXPECT_TRUE(out.inference.wrong_step_suspected);
  ASSERT_EQ(out.decision.kind, DecisionKind::ask);
  const auto answer = s.answer("yes, I did");
  EXPECT_EQ(answer.answer, Answer::yes);
  EXPECT_TRUE(answer.step_completed);
  if (out.decision.question->step == *d->find_step("use_soap")) {
    // The confirmed step was folded in: the belief moves on to rinsing.
    EXPECT_EQ(s.belief().summary().predicted_next_step(), *d->find_step("rinse_hand"));
  }
}

TEST(Dialogue, NoLeadsToTheNextInstruction) {
  const auto d = load_domain("kitchen");
  Session s(d, with_policy(PolicyKind::greedy), 1);
  s.observe(effects_of(*d, "turn_on_faucet_1"));
  s.observe(effects_of(*d, "use_soap"));
  ASSERT_EQ(s.observe(effects_of(*d, "turn_off_faucet_1")).decision.kind, DecisionKind::ask);
  const auto a = s.answer("no, I turned it off");
  EXPECT_EQ(a.answer, Answer::no);
  ASSERT_EQ(a.decision.kind, DecisionKind::inform);
  // The repair makes turning the faucet back on the next step of washing.
  EXPECT_EQ(a.decision.instruction->step, *d->find_step("turn_on_faucet_1"));
  EXPECT_EQ(a.decision.instruction->text, "Please turn on the faucet.");
  EXPECT_FALSE(s.open_question());
}

TEST(Dialogue, UnclearReasksOnceThenGivesUpWithoutChangingTheBelief) {
  const auto d = load_domain("kitchen");
  Session s(d, with_policy(PolicyKind::always_ask), 1);
  s.observe(effects_of(*d, "turn_on_faucet_1"));
  const auto before = s.belief().explanations().size();
  auto a = s.answer("hmm");
  EXPECT_EQ(a.answer, Answer::unclear);
  EXPECT_EQ(a.decision.kind, DecisionKind::ask);
  EXPECT_TRUE(s.open_question());
  EXPECT_EQ(s.belief().explanations().size(), before);
  a = s.answer("");
  EXPECT_EQ(a.decision.kind, DecisionKind::wait);
  EXPECT_FALSE(s.open_question());
  // Closed unanswered: same belief as never asking.
  Session htn(d, with_policy(PolicyKind::htn), 1);
  htn.observe(effects_of(*d, "turn_on_faucet_1"));
  EXPECT_EQ(s.belief().summary().goal_probability, htn.belief().summary().goal_probability);
}

TEST(Dialogue, AnswerWithoutAQuestionIsIgnored) {
  const auto d = load_domain("kitchen");
  Session s(d, with_policy(PolicyKind::htn), 1);
  s.observe(effects_of(*d, "turn_on_faucet_1"));
  const auto goals = s.belief().summary().goal_probability;
  const auto a = s.answer("yes");
  EXPECT_FALSE(a.applied);
  EXPECT_EQ(s.belief().summary().goal_probability, goals);
}

TEST(Dialogue, NextEventClosesAnOpenQuestionUnanswered) {
  const auto d = load_domain("kitchen");
  Session s(d, with_policy(PolicyKind::always_ask), 1);
  s.observe(effects_of(*d, "turn_on_faucet_1"));
  ASSERT_TRUE(s.open_question());
  const auto out = s.observe(effects_of(*d, "use_soap"));
  EXPECT_TRUE(out.closed_unanswered);
  EXPECT_EQ(out.decision.kind, DecisionKind::ask);  // a new question about the new step
}

TEST(AnswerUpdate, YesFavoursExplanationsExpectingTheStep) {
  // After turn_on_faucet_1: wash (pending use_soap) vs tea/coffee (pending
  // add_water_kettle_1). "Did you just fill the kettle?" ... the next step.
  const auto d = load_domain("kitchen");
  Session s(d, with_policy(PolicyKind::always_ask), 1);
  s.observe(effects_of(*d, "turn_on_faucet_1"));
  s.answer("yes");
  const StepId kettle = *d->find_step("add_water_kettle_1");
  const auto out = s.observe({}, Decision{DecisionKind::ask, Question{kettle, "Did you just fill the kettle with water?"}, {}});
  ASSERT_FALSE(out.step_completed);
  s.answer("yes");
  const auto& goals = s.belief().summary().goal_probability;  // wash, tea, coffee
  EXPECT_LT(goals[0], 0.05);
  EXPECT_NEAR(goals[1], goals[2], 1e-9);
  EXPECT_EQ(s.belief().summary().predicted_next_step(), *d->find_step("turn_off_faucet_1"));
}

// Issue 9: the answer's likelihood counts once. On an ambiguous step (soap or
// kettle), "no, I didn't use the soap" moves the odds of washing against the
// other goals by the table's 0.01 / 0.99 (about 1 : 99), not its square (1 : 9,801).
TEST(AnswerUpdate, AnAnswerCountsOnce) {
  const auto d = load_domain("kitchen");
  auto ambiguous = [&](Recognizer& r) {
    r.complete(r.infer(effects_of(*d, "turn_on_faucet_1")));
    auto readings = effects_of(*d, "use_soap");
    for (const auto& e : effects_of(*d, "add_water_kettle_1")) readings.push_back(e);
    return r.infer(readings);
  };
  auto washing_odds = [](const Recognizer& r) {
    const auto& g = r.summary().goal_probability;  // wash, tea, coffee
    return g[0] / (g[1] + g[2]);
  };
  Recognizer unasked(d, RecognitionConfig::paper(), 0.9), denied(d, RecognitionConfig::paper(), 0.9);
  unasked.complete(ambiguous(unasked));
  const auto inf = ambiguous(denied);
  ASSERT_FALSE(inf.wrong_step_suspected);
  complete_step(denied, inf, Answer::no, *d->find_step("use_soap"), AnswerModel::paper());
  const double factor = washing_odds(denied) / washing_odds(unasked);
  EXPECT_GT(factor, 1.0 / 300.0);
  EXPECT_LT(factor, 1.0 / 30.0);
}

TEST(AnswerUpdate, PaperTableIsStrongerThanTheFinalCodesReweighting) {
  // After turn_on_faucet_1 the sensors report both use_soap's and
  // add_water_kettle_1's effects: the step is ambiguous. "Yes, I used the soap"
  // moves the belief toward washing; the paper's 0.99/0.01 table more than the
  // research code's 1/0.5.
  const auto d = load_domain("kitchen");
  auto run = [&](const AnswerModel& model) {
    Recognizer r(d, RecognitionConfig::paper(), 0.9);
    r.complete(r.infer(effects_of(*d, "turn_on_faucet_1")));
    auto readings = effects_of(*d, "use_soap");
    for (const auto& e : effects_of(*d, "add_water_kettle_1")) readings.push_back(e);
    const auto inf = r.infer(readings);
    EXPECT_FALSE(inf.wrong_step_suspected);
    complete_step(r, inf, Answer::yes, *d->find_step("use_soap"), model);
    return r.summary().goal_probability[0];  // wash_hand
  };
  Recognizer none(d, RecognitionConfig::paper(), 0.9);
  none.complete(none.infer(effects_of(*d, "turn_on_faucet_1")));
  auto readings = effects_of(*d, "use_soap");
  for (const auto& e : effects_of(*d, "add_water_kettle_1")) readings.push_back(e);
  none.complete(none.infer(readings));
  const double unasked = none.summary().goal_probability[0];
  const double paper = run(AnswerModel::paper()), final_code = run(AnswerModel::final_code());
  EXPECT_GT(final_code, unasked);
  EXPECT_GT(paper, final_code);
  EXPECT_GT(paper, 0.95);
}

// Issue 9: with perfect sensors and an expected step, there is nothing to ask
// (the belief is sure the step went fine), with or without a search.
TEST(QuietWhenSure, PerfectSensorsAndExpectedStepsNeverAsk) {
  const auto d = load_domain("kitchen");
  for (int sims : {0, 50}) {
    auto config = with_policy(PolicyKind::d4gr);
    config.sensor_reliability = 1.0;
    config.planner.simulations = sims;
    Session s(d, config, 5);
    for (const char* step : {"turn_on_faucet_1", "use_soap", "rinse_hand", "turn_off_faucet_1", "dry_hand"})
      EXPECT_EQ(s.observe(effects_of(*d, step)).decision.kind, DecisionKind::wait) << step << " sims " << sims;
  }
}

// Issue 9, kitchen case 7 with perfect sensors: after the hands are dried the
// task is over; no question about the kettle, no instruction to turn on the faucet.
TEST(QuietWhenSure, NeverAsksOrInstructsAboutAFinishedTask) {
  const auto d = load_domain("kitchen");
  const auto scenarios = api::load_scenario_dir(D4GR_SOURCE_DIR "/domains/scenarios/kitchen", *d);
  auto config = with_policy(PolicyKind::d4gr);
  config.sensor_reliability = 1.0;
  for (const auto& sc : scenarios) {
    if (sc.case_number != 7) continue;
    Session s(d, config, 1);
    bool finished = false;
    for (const auto& step : sc.steps) {
      std::vector<SensorReading> readings;
      for (const auto& e : d->steps[static_cast<std::size_t>(step.step)].effect) readings.push_back({e.attribute, e.value});
      const auto out = s.observe(readings);
      if (finished) {
        EXPECT_EQ(out.decision.kind, DecisionKind::wait) << "asked after the task was over";
      }
      if (out.decision.question) {
        const auto a = s.answer(out.decision.question->step == step.step ? Answer::yes : Answer::no);
        if (finished && a.decision.instruction) ADD_FAILURE() << "instructed " << a.decision.instruction->text;
      }
      finished = finished || !s.finished_goals().empty();
    }
    EXPECT_TRUE(finished);
    for (const auto& i : s.next_instructions(3)) EXPECT_NE(i.step, *d->find_step("turn_on_faucet_1"));
  }
}

TEST(Determinism, SameSeedSameDecisionsAndBeliefs) {
  const auto d = load_domain("kitchen");
  auto config = with_policy(PolicyKind::d4gr);
  config.planner.simulations = 20;
  auto run = [&] {
    Session s(d, config, 42);
    World w(d, 0.8, 9);
    std::vector<int> decisions;
    for (const char* step : {"turn_on_faucet_1", "use_soap", "rinse_hand", "turn_off_faucet_1", "dry_hand"}) {
      const auto out = s.observe(w.execute(*d->find_step(step)));
      decisions.push_back(out.decision.question ? out.decision.question->step : -1);
      if (s.open_question()) s.answer("yes");
    }
    return std::make_pair(decisions, s.belief().summary().goal_probability);
  };
  EXPECT_EQ(run(), run());
}

TEST(Determinism, EvaluationIsReproducibleButForTimings) {
  const auto d = load_domain("kitchen");
  const auto scenarios = api::load_scenario_dir(D4GR_SOURCE_DIR "/domains/scenarios/kitchen", *d);
  EvalSettings settings;
  settings.trials = 2;
  settings.session.planner.simulations = 10;
  const Clock clock = [] { return 0.0; };
  for (const auto& sc : scenarios) {
    if (sc.case_number != 11) continue;
    const auto a = evaluate_case(d, sc, PolicyKind::d4gr, 0.8, settings, clock);
    const auto b = evaluate_case(d, sc, PolicyKind::d4gr, 0.8, settings, clock);
    EXPECT_EQ(a.goal_accuracy, b.goal_accuracy);
    EXPECT_EQ(a.plan_accuracy, b.plan_accuracy);
    EXPECT_EQ(a.question_frequency, b.question_frequency);
    EXPECT_EQ(a.cumulative_reward, b.cumulative_reward);
    settings.seed = 2;
    const auto c = evaluate_case(d, sc, PolicyKind::htn, 0.8, settings, clock);
    settings.seed = 1;
    const auto e = evaluate_case(d, sc, PolicyKind::htn, 0.8, settings, clock);
    EXPECT_NE(std::make_pair(c.goal_accuracy, c.plan_accuracy), std::make_pair(e.goal_accuracy, e.plan_accuracy));
  }
}

TEST(Evaluation, NearNoiselessSingleGoalCorrectStepsReachTheGroundTruth) {
  EvalSettings settings;
  settings.trials = 3;
  const Clock clock = [] { return 0.0; };
  for (const char* name : {"kitchen", "blocks"}) {
    const auto d = load_domain(name);
    const auto scenarios = api::load_scenario_dir(D4GR_SOURCE_DIR "/domains/scenarios/" + std::string(name), *d);
    for (const auto& sc : scenarios) {
      if (sc.category != Category::single_goal_correct_steps) continue;
      const auto r = evaluate_case(d, sc, PolicyKind::htn, 0.999, settings, clock);
      if (std::string(name) == "kitchen") {
        EXPECT_GE(r.goal_accuracy, 0.999) << name << " case " << sc.case_number;
        EXPECT_GE(r.plan_accuracy, 0.999) << name << " case " << sc.case_number;
      } else {
        // Blocks words share prefixes (TONE, TUNE, CAPSTONE all start N→E):
        // until the words diverge the goal masses tie, so the labels cannot
        // all be met; every step once they diverge must be.
        EXPECT_GE(r.goal_accuracy, 0.6) << name << " case " << sc.case_number;
        EXPECT_GE(r.plan_accuracy, 0.6) << name << " case " << sc.case_number;
      }
    }
  }
}

}  // namespace
}  // namespace d4gr

namespace d4gr {
namespace {

TEST(Determinism, ReplayingRecordedDecisionsThenPlanningMatchesAnUninterruptedSession) {
  const auto d = load_domain("kitchen");
  SessionConfig config;
  config.policy = PolicyKind::d4gr;
  config.sensor_reliability = 0.8;
  config.planner.simulations = 30;
  World world(d, 0.8, 4);
  std::vector<std::vector<SensorReading>> readings;
  for (const char* step : {"turn_on_faucet_1", "use_soap", "rinse_hand", "turn_off_faucet_1", "dry_hand"})
    readings.push_back(world.execute(*d->find_step(step)));
  Session live(d, config, 77), restored(d, config, 77);
  std::vector<Decision> log;
  for (std::size_t i = 0; i + 1 < readings.size(); ++i) {
    const auto out = live.observe(readings[i]);
    log.push_back(out.decision);
    if (live.open_question()) live.answer("yes");
  }
  for (std::size_t i = 0; i + 1 < readings.size(); ++i) {  // the restart: recorded decisions, no planning
    restored.observe(readings[i], log[i]);
    if (restored.open_question()) restored.answer("yes");
  }
  const auto a = live.observe(readings.back());
  const auto b = restored.observe(readings.back());
  EXPECT_EQ(a.decision.kind, b.decision.kind);
  EXPECT_EQ(a.decision.question.has_value(), b.decision.question.has_value());
  if (a.decision.question && b.decision.question) {
    EXPECT_EQ(a.decision.question->step, b.decision.question->step);
  }
  EXPECT_EQ(live.belief().summary().goal_probability, restored.belief().summary().goal_probability);
}

}  // namespace
}  // namespace d4gr
