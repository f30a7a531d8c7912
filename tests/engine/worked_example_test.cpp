// The worked example of algorithm.md §10 (kitchen, paper settings, r = 0.9,
// first step turn_on_faucet_1 with the faucet sensor reading "on"), and the
// wrong-step path of kitchen Case 7, on the shipped domain file.
#include <gtest/gtest.h>

#include "d4gr/api/domain_json.hpp"
#include "d4gr/recognizer.hpp"
#include "d4gr/session.hpp"

namespace d4gr {
namespace {

std::shared_ptr<const Domain> kitchen() {
  auto loaded = api::load_domain_file(D4GR_SOURCE_DIR "/domains/kitchen.json");
  if (auto* err = std::get_if<api::LoadError>(&loaded)) ADD_FAILURE() << err->summary();
  return std::get<std::shared_ptr<const Domain>>(loaded);
}

StepId step(const Domain& d, const char* name) { return *d.find_step(name); }

std::vector<SensorReading> effects_of(const Domain& d, const char* name) {
  std::vector<SensorReading> out;
  for (const auto& e : d.steps[static_cast<std::size_t>(step(d, name))].effect) out.push_back({e.attribute, e.value});
  return out;
}

int goal_index(const Domain& d, const char* name) {
  for (std::size_t g = 0; g < d.goals.size(); ++g)
    if (d.methods[static_cast<std::size_t>(d.goals[g])].name == name) return static_cast<int>(g);
  return -1;
}

TEST(WorkedExample, FirstKitchenStepAtReliability0_9) {
  const auto d = kitchen();
  Recognizer r(d, RecognitionConfig::paper(), 0.9);
  const auto inf = r.infer(effects_of(*d, "turn_on_faucet_1"));
  const StepId on = step(*d, "turn_on_faucet_1"), kettle = step(*d, "switch_on_kettle_1");
  ASSERT_EQ(inf.candidates.size(), 2u);
  EXPECT_NEAR(inf.prior_of(on), 1.5, 1e-12);
  EXPECT_NEAR(inf.prior_of(kettle), 1.0 / 3 + 0.25 + 0.25, 1e-12);
  EXPECT_NEAR(inf.likelihood_ratio[0], 0.891892, 1e-6);
  EXPECT_NEAR(inf.likelihood_ratio[1], 1.50501e-4, 1e-9);
  EXPECT_NEAR(inf.other_happen, -0.33796, 1e-5);
  EXPECT_FALSE(inf.wrong_step_suspected);
  EXPECT_NEAR(inf.posterior_of(on), 0.999906, 1e-6);
  EXPECT_NEAR(inf.posterior_of(kettle), 9.37e-5, 1e-7);
  r.complete(inf);
  const auto& s = r.summary();
  EXPECT_EQ(s.explanation_count, 3u);
  EXPECT_NEAR(s.goal_probability[static_cast<std::size_t>(goal_index(*d, "wash_hand"))], 0.35737, 1e-5);
  EXPECT_NEAR(s.goal_probability[static_cast<std::size_t>(goal_index(*d, "make_tea"))], 0.32131, 1e-5);
  EXPECT_NEAR(s.goal_probability[static_cast<std::size_t>(goal_index(*d, "make_coffee"))], 0.32131, 1e-5);
  // The branch probability of prepare_hot_water b0 on the prior belief is
  // 0.891 / (0.891 + 0.1) = 0.899092: tea = wash * 0.899092.
  EXPECT_NEAR(s.goal_probability[1] / s.goal_probability[0], 0.899092, 1e-6);
  EXPECT_NEAR(s.next_step_probability[static_cast<std::size_t>(step(*d, "use_soap"))], 0.35737, 1e-5);
  EXPECT_NEAR(s.next_step_probability[static_cast<std::size_t>(step(*d, "add_water_kettle_1"))], 0.64263, 1e-5);
  EXPECT_EQ(s.predicted_next_step(), step(*d, "add_water_kettle_1"));
}

TEST(WorkedExample, LikelihoodsWithTheNearNoiselessSensorFile) {
  const auto d = kitchen();
  Recognizer r(d, RecognitionConfig::paper(), 0.999);
  const auto inf = r.infer(effects_of(*d, "turn_on_faucet_1"));
  EXPECT_NEAR(inf.likelihood_ratio[0], 0.98902, 1e-5);
  EXPECT_NEAR(inf.likelihood_ratio[1], 1.11432e-10, 1e-14);
}

TEST(WorkedExample, UniformInitialisationOfTheResearchPomdpVersion) {
  const auto d = kitchen();
  auto config = RecognitionConfig::paper();
  config.initialisation = Initialisation::uniform;
  Recognizer r(d, config, 0.9);
  const auto inf = r.infer(effects_of(*d, "turn_on_faucet_1"));
  EXPECT_NEAR(inf.prior_of(step(*d, "turn_on_faucet_1")), 0.5 + 1.0 / 3 + 0.25 + 0.25, 1e-12);
}

TEST(WrongStep, KitchenCase7TurningTheFaucetOffAfterSoap) {
  const auto d = kitchen();
  Recognizer r(d, RecognitionConfig::paper(), 0.999);
  for (const char* s : {"turn_on_faucet_1", "use_soap"}) {
    const auto inf = r.infer(effects_of(*d, s));
    ASSERT_FALSE(inf.wrong_step_suspected) << s;
    r.complete(inf);
  }
  EXPECT_EQ(r.summary().predicted_next_step(), step(*d, "rinse_hand"));
  const auto inf = r.infer(effects_of(*d, "turn_off_faucet_1"));
  // turn_off_faucet_1 is neither pending nor a start step: not even a candidate.
  for (auto c : inf.candidates) EXPECT_NE(c, step(*d, "turn_off_faucet_1"));
  EXPECT_GT(inf.other_happen, 0.76);
  EXPECT_TRUE(inf.wrong_step_suspected);
  r.complete(inf);
  EXPECT_TRUE(r.summary().wrong_step_handled);
  // The new reading undoes turn_on_faucet_1: the repair makes it pending again
  // and moves the faucet belief to "off".
  EXPECT_EQ(r.summary().predicted_next_step(), step(*d, "turn_on_faucet_1"));
  const auto faucet = *d->find_attribute("faucet_1.state");
  EXPECT_GT(r.belief(faucet, *d->attributes[static_cast<std::size_t>(faucet)].find_value("off")), 0.9);
  // The person then turns the faucet on again: washing continues in the
  // repaired explanation while tea and coffee may start afresh, as at step 0.
  const auto again = r.infer(effects_of(*d, "turn_on_faucet_1"));
  EXPECT_FALSE(again.wrong_step_suspected);
  r.complete(again);
  EXPECT_EQ(r.summary().explanation_count, 3u);
  EXPECT_NEAR(r.summary().next_step_probability[static_cast<std::size_t>(step(*d, "use_soap"))], 1.0 / 3, 1e-3);
}

TEST(SessionCopy, IsIndependentAndCheap) {
  const auto d = kitchen();
  SessionConfig config;
  config.policy = PolicyKind::htn;
  Session a(d, config, 1);
  a.observe(effects_of(*d, "turn_on_faucet_1"));
  Session b = a;  // the planner clones beliefs like this
  b.observe(effects_of(*d, "use_soap"));
  EXPECT_EQ(a.step_index(), 1);
  EXPECT_EQ(b.step_index(), 2);
  EXPECT_NE(a.belief().summary().next_step_probability, b.belief().summary().next_step_probability);
  EXPECT_LT(a.belief().approximate_bytes(), 64u * 1024u);
}

}  // namespace
}  // namespace d4gr
