// POUCT against the exact solution of the Tiger POMDP (Kaelbling et al. 1998):
// the finite-horizon optimal Q-values from a belief, computed by enumerating
// the belief tree, must be what the planner's root values converge to.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>

#include "d4gr/pouct.hpp"

namespace d4gr {
namespace {

constexpr double kHearCorrect = 0.85;
constexpr double kListen = -1.0, kTreasure = 10.0, kTiger = -100.0;
enum Action { listen = 0, open_left = 1, open_right = 2 };

struct Tiger {
  using State = int;  // 0: tiger behind the left door, 1: right
  double p_left;      // belief that the tiger is left
  int action_count() const { return 3; }
  State sample_root(Rng& rng) const { return rng.uniform() < p_left ? 0 : 1; }
  Outcome step(State& s, int a, Rng& rng) const {
    Outcome out;
    if (a == listen) {
      out.reward = kListen;
      const bool correct = rng.uniform() < kHearCorrect;
      out.observation = correct ? s : 1 - s;
    } else {
      const int opened = a == open_left ? 0 : 1;
      out.reward = opened == s ? kTiger : kTreasure;
      s = rng.uniform() < 0.5 ? 0 : 1;  // the problem resets
      out.observation = 2;
    }
    return out;
  }
  int rollout_action(const State&, Rng& rng) const { return static_cast<int>(rng.below(3)); }
};

// Exact Q(b, a) with `horizon` steps to go and discount gamma.
double exact_value(double p_left, int horizon, double gamma);
double exact_q(double p_left, int a, int horizon, double gamma) {
  if (horizon == 0) return 0.0;
  if (a == listen) {
    const double hear_left = p_left * kHearCorrect + (1 - p_left) * (1 - kHearCorrect);
    const double b_left = p_left * kHearCorrect / hear_left;
    const double b_right = p_left * (1 - kHearCorrect) / (1 - hear_left);
    return kListen + gamma * (hear_left * exact_value(b_left, horizon - 1, gamma) +
                              (1 - hear_left) * exact_value(b_right, horizon - 1, gamma));
  }
  const double p_tiger = a == open_left ? p_left : 1 - p_left;
  return p_tiger * kTiger + (1 - p_tiger) * kTreasure + gamma * exact_value(0.5, horizon - 1, gamma);
}
double exact_value(double p_left, int horizon, double gamma) {
  if (horizon == 0) return 0.0;
  double best = -1e300;
  for (int a = 0; a < 3; ++a) best = std::max(best, exact_q(p_left, a, horizon, gamma));
  return best;
}

PouctConfig config(int horizon) {
  PouctConfig c;
  c.simulations = 60000;
  c.max_depth = horizon;
  c.discount = 0.95;
  c.exploration = 110.0;  // on the scale of the rewards
  return c;
}

TEST(PouctTiger, ChoosesTheExactOptimumAndEstimatesItsValue) {
  // Beliefs and horizons where listening and opening are each optimal.
  const std::array<std::pair<double, int>, 6> cases{{{0.5, 2}, {0.5, 3}, {0.85, 2}, {0.97, 1}, {0.97, 3}, {0.999, 2}}};
  for (const auto& [p_left, horizon] : cases) {
    const Tiger model{p_left};
    Pouct<Tiger> planner(model, config(horizon));
    Rng rng(7);
    const int chosen = planner.plan(rng);
    int best = 0;
    for (int a = 1; a < 3; ++a)
      if (exact_q(p_left, a, horizon, 0.95) > exact_q(p_left, best, horizon, 0.95)) best = a;
    EXPECT_EQ(chosen, best) << "p_left " << p_left << " horizon " << horizon;
    // The optimal action gets most visits, so its estimate converges; the
    // others keep early rollout estimates, which POUCT only bounds from above.
    const auto q = planner.root_values();
    EXPECT_NEAR(q[static_cast<std::size_t>(best)], exact_q(p_left, best, horizon, 0.95), 1.0)
        << "p_left " << p_left << " horizon " << horizon;
    for (int a = 0; a < 3; ++a) EXPECT_LE(q[static_cast<std::size_t>(a)], q[static_cast<std::size_t>(best)] + 1e-9);
  }
}

TEST(PouctTiger, ListensWhenUnsureAndOpensTheSafeDoorWhenSure) {
  const Tiger unsure{0.5}, sure_left{0.97};
  Rng rng(1);
  Pouct<Tiger> a(unsure, config(3));
  EXPECT_EQ(a.plan(rng), listen);
  Pouct<Tiger> b(sure_left, config(1));  // one step to go: take the treasure
  EXPECT_EQ(b.plan(rng), open_right);
}

TEST(PouctTiger, IsDeterministicGivenTheSeed) {
  const Tiger model{0.6};
  auto c = config(4);
  c.simulations = 500;
  Pouct<Tiger> a(model, c), b(model, c);
  Rng ra(42), rb(42);
  EXPECT_EQ(a.plan(ra), b.plan(rb));
  EXPECT_EQ(a.root_values(), b.root_values());
  EXPECT_EQ(a.root_visits(), b.root_visits());
}

}  // namespace
}  // namespace d4gr
