// POUCT: partially observable UCT (Silver & Veness 2010), the online planner
// of POMCP without the particle reinvigoration — each simulation starts from
// a state sampled from the current belief and walks a tree of action and
// observation histories.
//
// Written against a narrow generative model, in the style of AI-Toolbox:
//   struct Model {
//     using State = ...;                                   // copyable
//     int action_count() const;
//     State sample_root(Rng&) const;                       // from the belief
//     Outcome step(State&, int action, Rng&) const;        // s <- s', returns o, r
//     int rollout_action(const State&, Rng&) const;        // default policy
//   };
// Each action's immediate reward is credited to that action's node:
// Q(h, a) <- mean of r(s, a) + gamma * V(h a o) (the research code's MCTS
// misaligns this, algorithm.md §9.3 D1). UCB1: Q + c sqrt(ln(N(h) + 1) / N(h, a)),
// unvisited actions first, in order. Deterministic given the Rng.
// The parameter that matters most is the simulation count; c must be on the
// scale of the rewards. A short rollout (rollout_depth) lowers the variance of
// the leaf estimates: with few simulations the returns of long random
// futures, common to every action, would drown the differences between
// actions. So that every leaf still stands for the same horizon (max_depth),
// a truncated rollout is completed with the mean step reward of all rollout
// steps so far times the remaining discount mass; without that, rarely visited
// actions (with short explored futures) would look better than well explored
// ones whenever rewards are negative.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
#include <vector>

#include "d4gr/rng.hpp"

namespace d4gr {

struct Outcome {
  int observation = 0;
  double reward = 0.0;
  bool terminal = false;
};

struct PouctConfig {
  int simulations = 100;
  std::optional<double> time_budget_ms;
  int max_depth = 19;
  std::optional<int> rollout_depth;  // steps a leaf's rollout may take (default: up to max_depth)
  double exploration = 1.0;
  double discount = 0.95;
};

template <class Model>
class Pouct {
 public:
  using State = typename Model::State;

  Pouct(const Model& model, PouctConfig config) : model_(model), config_(config) {}

  // Runs the simulations and returns the best root action (max Q, ties: lowest index).
  int plan(Rng& rng) {
    nodes_.clear();
    rollout_reward_sum_ = 0.0;
    rollout_steps_ = 0;
    nodes_.push_back(make_node());
    simulations_ = 0;
    const auto start = std::chrono::steady_clock::now();
    for (int i = 0; i < config_.simulations; ++i) {
      if (config_.time_budget_ms && i > 0) {
        const std::chrono::duration<double, std::milli> spent = std::chrono::steady_clock::now() - start;
        if (spent.count() >= *config_.time_budget_ms) break;
      }
      State s = model_.sample_root(rng);
      simulate(s, 0, 0, rng);
      ++simulations_;
    }
    return best_root_action();
  }

  std::vector<double> root_values() const {
    std::vector<double> q;
    for (const auto& a : nodes_.front().actions) q.push_back(a.visits > 0 ? a.value : std::numeric_limits<double>::quiet_NaN());
    return q;
  }
  std::vector<int> root_visits() const {
    std::vector<int> n;
    for (const auto& a : nodes_.front().actions) n.push_back(a.visits);
    return n;
  }
  int simulations_run() const { return simulations_; }

 private:
  struct ActionNode {
    double value = 0.0;
    int visits = 0;
    std::vector<std::pair<int, int>> children;  // (observation, node index)
  };
  struct HistoryNode {
    int visits = 0;
    std::vector<ActionNode> actions;
  };

  HistoryNode make_node() const {
    HistoryNode n;
    n.actions.resize(static_cast<std::size_t>(model_.action_count()));
    return n;
  }

  int best_root_action() const {
    const auto& actions = nodes_.front().actions;
    int best = 0;
    double best_q = -std::numeric_limits<double>::infinity();
    for (std::size_t a = 0; a < actions.size(); ++a)
      if (actions[a].visits > 0 && actions[a].value > best_q) {
        best_q = actions[a].value;
        best = static_cast<int>(a);
      }
    return best;
  }

  int select(const HistoryNode& node) const {
    int best = 0;
    double best_u = -std::numeric_limits<double>::infinity();
    const double log_n = std::log(static_cast<double>(node.visits) + 1.0);
    for (std::size_t a = 0; a < node.actions.size(); ++a) {
      const auto& act = node.actions[a];
      if (act.visits == 0) return static_cast<int>(a);
      const double u = act.value + config_.exploration * std::sqrt(log_n / act.visits);
      if (u > best_u) {
        best_u = u;
        best = static_cast<int>(a);
      }
    }
    return best;
  }

  double rollout(State& s, int depth, Rng& rng) {
    double total = 0.0, discount = 1.0;
    const int end = config_.rollout_depth ? std::min(config_.max_depth, depth + *config_.rollout_depth) : config_.max_depth;
    int d = depth;
    for (; d < end; ++d) {
      const Outcome out = model_.step(s, model_.rollout_action(s, rng), rng);
      total += discount * out.reward;
      rollout_reward_sum_ += out.reward;
      rollout_steps_ += 1;
      discount *= config_.discount;
      if (out.terminal) return total;
    }
    if (d < config_.max_depth && rollout_steps_ > 0) {
      // Complete the horizon: sum_{t=d}^{max_depth-1} gamma^(t-depth) * mean step reward.
      double tail = 0.0, g = discount;
      for (int t = d; t < config_.max_depth; ++t, g *= config_.discount) tail += g;
      total += tail * rollout_reward_sum_ / static_cast<double>(rollout_steps_);
    }
    return total;
  }

  double simulate(State& s, int node_index, int depth, Rng& rng) {
    if (depth >= config_.max_depth) return 0.0;
    const int a = select(nodes_[static_cast<std::size_t>(node_index)]);
    const Outcome out = model_.step(s, a, rng);
    double future = 0.0;
    if (!out.terminal) {
      int child = -1;
      for (const auto& [o, idx] : nodes_[static_cast<std::size_t>(node_index)].actions[static_cast<std::size_t>(a)].children)
        if (o == out.observation) child = idx;
      if (child < 0) {
        // New history: add it and estimate its value with a rollout.
        child = static_cast<int>(nodes_.size());
        nodes_.push_back(make_node());
        nodes_[static_cast<std::size_t>(node_index)].actions[static_cast<std::size_t>(a)].children.emplace_back(out.observation, child);
        future = rollout(s, depth + 1, rng);
        nodes_[static_cast<std::size_t>(child)].visits += 1;
      } else {
        future = simulate(s, child, depth + 1, rng);
      }
    }
    const double r = out.reward + config_.discount * future;
    auto& node = nodes_[static_cast<std::size_t>(node_index)];
    auto& act = node.actions[static_cast<std::size_t>(a)];
    node.visits += 1;
    act.visits += 1;
    act.value += (r - act.value) / act.visits;
    return r;
  }

  const Model& model_;
  PouctConfig config_;
  std::vector<HistoryNode> nodes_;
  int simulations_ = 0;
  double rollout_reward_sum_ = 0.0;  // over every rollout step of this plan() call
  long rollout_steps_ = 0;
};

}  // namespace d4gr
