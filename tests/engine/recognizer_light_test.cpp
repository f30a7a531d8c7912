// Posteriors on the one-light domain, computed by hand (see the comments).
#include <gtest/gtest.h>

#include "d4gr/recognizer.hpp"
#include "toy_domain.hpp"

namespace d4gr {
namespace {

TEST(RecognizerLight, FirstStepMatchesHandComputation) {
  auto domain = test::light_domain();
  ASSERT_TRUE(validate(*domain).empty());
  Recognizer r(domain, RecognitionConfig::paper(), 0.9);
  const SensorReading on{0, 0};
  const auto inf = r.infer(std::span(&on, 1));
  // prior(turn_on) = 1 (pending, the only goal's start) + 1/(1 + 1) (unstarted-goal term).
  ASSERT_EQ(inf.candidates.size(), 1u);
  EXPECT_DOUBLE_EQ(inf.prior[0], 1.5);
  // H = B(off) L(on) = 0.9 * 0.9; N = 0.1 * 0.9 + 0.9 * 0.1.
  EXPECT_NEAR(inf.likelihood_ratio[0], 0.81 / (0.81 + 0.18), 1e-12);
  EXPECT_NEAR(inf.other_happen, 1.0 - 1.5 * 0.81 / 0.99, 1e-12);
  EXPECT_FALSE(inf.wrong_step_suspected);
  r.complete(inf);
  const auto& s = r.summary();
  EXPECT_EQ(s.explanation_count, 1u);
  EXPECT_DOUBLE_EQ(s.goal_probability[0], 1.0);
  EXPECT_DOUBLE_EQ(s.next_step_probability[1], 1.0);  // turn_off expected next
  EXPECT_DOUBLE_EQ(s.next_step_probability[0], 0.0);
  // World: B'(on) ∝ 0.9 (eps 0.1 + (1 - eps) 0.9), B'(off) ∝ 0.1 eps 0.9.
  const double eps = 1e-5;
  const double on_mass = 0.9 * (eps * 0.1 + (1 - eps) * 0.9), off_mass = 0.1 * eps * 0.9;
  EXPECT_NEAR(r.belief(0, 0), on_mass / (on_mass + off_mass), 1e-12);
}

TEST(RecognizerLight, CompletingTheGoalEmptiesTheForest) {
  auto domain = test::light_domain();
  Recognizer r(domain, RecognitionConfig::paper(), 0.9);
  const SensorReading on{0, 0}, off{0, 1};
  r.complete(r.infer(std::span(&on, 1)));
  const auto inf = r.infer(std::span(&off, 1));
  EXPECT_FALSE(inf.wrong_step_suspected);
  r.complete(inf);
  // The goal is complete: no explanation has it ongoing; the start step is pending again.
  EXPECT_DOUBLE_EQ(r.summary().goal_probability[0], 0.0);
  ASSERT_EQ(r.explanations().size(), 1u);
  ASSERT_EQ(r.explanations()[0].pending.size(), 1u);
  EXPECT_EQ(r.explanations()[0].pending[0].step, 0);
}

TEST(RecognizerLight, ClosedFormLikelihoodEqualsTheDoubleSum) {
  // With cond 0.999 / 0.001 the research code sums over every (before, after)
  // pair; the closed form must agree. One binary attribute, step turn_on.
  auto domain = test::light_domain();
  auto config = RecognitionConfig::paper();
  config.cond_satisfy = 0.999;
  config.cond_not_satisfy = 0.001;
  Recognizer r(domain, config, 0.8);
  const SensorReading on{0, 0};
  const auto inf = r.infer(std::span(&on, 1));
  const double B[2] = {0.1, 0.9}, L[2] = {0.8, 0.2};  // values on, off; reading on
  double H = 0, N = 0;
  for (int b = 0; b < 2; ++b)
    for (int a = 0; a < 2; ++a) {
      const bool applies = b == 1 && a == 0;  // pre off, effect on
      H += B[b] * L[a] * (applies ? 0.999 : 0.001);
      N += B[b] * L[a] * (a == b ? 0.999 : 0.001);
    }
  EXPECT_NEAR(inf.likelihood_ratio[0], H / (H + N), 1e-12);
}

}  // namespace
}  // namespace d4gr
