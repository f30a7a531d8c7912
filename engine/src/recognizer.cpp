#include "d4gr/recognizer.hpp"

#include <algorithm>
#include <cmath>
#include <deque>
#include <stdexcept>

namespace d4gr {

namespace {

std::size_t idx(std::int32_t i) { return static_cast<std::size_t>(i); }

bool contains(const std::vector<StepId>& v, StepId s) { return std::find(v.begin(), v.end(), s) != v.end(); }

// Effect summary of §2.1 ExecuteSequence: per attribute, the step that last
// changed it to its current value.
void record_effects(const Domain& d, StepId step, std::vector<EffectRecord>& effects) {
  for (const auto& e : d.steps[idx(step)].effect) {
    auto it = std::find_if(effects.begin(), effects.end(),
                           [&](const EffectRecord& r) { return r.attribute == e.attribute; });
    if (it == effects.end()) {
      effects.push_back({e.attribute, e.value, step});
    } else if (it->value != e.value) {
      it->value = e.value;
      it->step = step;
    }
  }
}

}  // namespace

double StepInference::posterior_of(StepId s) const {
  for (std::size_t i = 0; i < candidates.size(); ++i)
    if (candidates[i] == s) return posterior[i];
  return 0.0;
}

double StepInference::prior_of(StepId s) const {
  for (std::size_t i = 0; i < candidates.size(); ++i)
    if (candidates[i] == s) return prior[i];
  return 0.0;
}

int StepSummary::top_goal() const {
  int best = -1;
  double best_p = 0.0;
  for (std::size_t g = 0; g < goal_probability.size(); ++g)
    if (goal_probability[g] > best_p) {
      best_p = goal_probability[g];
      best = static_cast<int>(g);
    }
  return best;
}

StepId StepSummary::predicted_next_step() const {
  StepId best = -1;
  double best_p = 0.0;
  for (std::size_t s = 0; s < next_step_probability.size(); ++s)
    if (next_step_probability[s] > best_p) {
      best_p = next_step_probability[s];
      best = static_cast<StepId>(s);
    }
  return best;
}

Recognizer::Recognizer(std::shared_ptr<const Domain> domain, RecognitionConfig config, double reliability)
    : domain_(std::move(domain)), config_(config), nominal_reliability_(reliability) {
  if (!domain_) throw std::invalid_argument("Recognizer needs a domain");
  if (!(reliability > 0.0 && reliability <= 1.0)) throw std::invalid_argument("sensor reliability must be in (0, 1]");
  initialise();
}

void Recognizer::initialise() {
  const Domain& d = *domain_;
  marginals_.assign(idx(d.value_count), 0.0);
  readings_.assign(d.attributes.size(), 0);
  reliability_.assign(d.attributes.size(), -1.0);
  for (std::size_t a = 0; a < d.attributes.size(); ++a) {
    const auto& attr = d.attributes[a];
    for (std::size_t v = 0; v < attr.values.size(); ++v) marginals_[idx(d.value_offset[a]) + v] = attr.initial_belief[v];
    readings_[a] = attr.initial_reading;
    if (attr.has_sensor) reliability_[a] = attr.nominal_sensor ? nominal_reliability_ : attr.fixed_reliability;
  }

  // §2.3: one explanation with an empty forest; the goals' start steps pending.
  Explanation e;
  e.probability = 1.0;
  e.pending_stale = false;
  std::vector<double> weight(d.steps.size(), 0.0);
  std::vector<bool> seen(d.steps.size(), false);
  const double goal_prior = 1.0 / static_cast<double>(d.goals.size());
  for (auto g : d.goals) {
    const auto& starts = d.methods[idx(g)].start_steps;
    for (auto s : starts) {
      weight[idx(s)] += goal_prior / static_cast<double>(starts.size());
      seen[idx(s)] = true;
    }
  }
  const auto distinct = std::count(seen.begin(), seen.end(), true);
  for (std::size_t s = 0; s < d.steps.size(); ++s) {
    if (!seen[s]) continue;
    const double w = config_.initialisation == Initialisation::goal_prior ? weight[s] : 1.0 / static_cast<double>(distinct);
    e.pending.push_back({static_cast<StepId>(s), w});
  }
  explanations_.clear();
  explanations_.push_back(std::move(e));
  summary_ = StepSummary{};
  summary_.goal_probability.assign(d.goals.size(), 0.0);
  summary_.next_step_probability.assign(d.steps.size(), 0.0);
  summary_.explanation_count = explanations_.size();
}

int Recognizer::goal_index(MethodId m) const {
  const auto& goals = domain_->goals;
  for (std::size_t g = 0; g < goals.size(); ++g)
    if (goals[g] == m) return static_cast<int>(g);
  return -1;
}

double Recognizer::belief(AttributeId a, ValueId v) const {
  return marginals_[idx(domain_->value_offset[idx(a)] + v)];
}

std::span<const double> Recognizer::marginal(AttributeId a) const {
  return {marginals_.data() + domain_->value_offset[idx(a)], domain_->attributes[idx(a)].values.size()};
}

double Recognizer::observation_likelihood(AttributeId a, ValueId x) const {
  double r = reliability_[idx(a)];
  if (r < 0.0) return 1.0;  // no sensor: uninformative
  // No sensor is perfect: a missed update of a "reliability 1" sensor must not
  // make the true step impossible.
  r = std::min(r, 1.0 - config_.sensor_miss_floor);
  const auto n = domain_->attributes[idx(a)].values.size();
  if (readings_[idx(a)] == x) return r;
  return n > 1 ? (1.0 - r) / static_cast<double>(n - 1) : 0.0;
}

// §2.5 in closed form. With cond_satisfy = 1 and cond_not_satisfy = 0,
//   H = sum over `before` satisfying pre(s) of p(before) * p(obs | apply(s, before))
//   N = sum over `before` of p(before) * p(obs | before)
// and both factor over the attributes of s. For general cond values the double
// sum of the research code equals cs*X + cn*(O - X) with O = sum of all
// observation likelihoods, so the closed form still holds.
double Recognizer::likelihood_ratio(StepId s) const {
  const Domain& d = *domain_;
  const Step& step = d.steps[idx(s)];
  double h = 1.0, n = 1.0, o = 1.0;
  auto visit = [&](AttributeId a) {
    const auto m = marginal(a);
    const Condition* c = step.condition_on(a);
    const Effect* e = step.effect_on(a);
    double ht = 0.0, nt = 0.0, ot = 0.0;
    for (std::size_t x = 0; x < m.size(); ++x) {
      const double l = observation_likelihood(a, static_cast<ValueId>(x));
      nt += m[x] * l;
      ot += l;
      const bool allowed = c == nullptr || c->allows(static_cast<ValueId>(x));
      if (allowed) ht += m[x] * (e ? observation_likelihood(a, e->value) : l);
    }
    h *= ht;
    n *= nt;
    o *= ot;
  };
  // The attribute set is pre ∪ effect; both lists are sorted by attribute.
  std::size_t i = 0, j = 0;
  while (i < step.precondition.size() || j < step.effect.size()) {
    AttributeId a;
    if (j >= step.effect.size() || (i < step.precondition.size() && step.precondition[i].attribute < step.effect[j].attribute)) {
      a = step.precondition[i++].attribute;
    } else if (i >= step.precondition.size() || step.effect[j].attribute < step.precondition[i].attribute) {
      a = step.effect[j++].attribute;
    } else {
      a = step.effect[j].attribute;
      ++i;
      ++j;
    }
    visit(a);
  }
  const double cs = config_.cond_satisfy, cn = config_.cond_not_satisfy;
  const double happen = cs * h + cn * (o - h);
  const double not_happen = cs * n + cn * (o - n);
  if (config_.likelihood_odds) {
    // p(readings | s) / p(readings | not s): the readings on attributes s does
    // not touch have the same likelihood under every candidate, so this is the
    // candidate's share of the full likelihood. H / (H + N) caps it at 1 and
    // lets a step that ignores a reported change look nearly as good as the
    // step that made it when r is not near 1.
    if (not_happen > 0.0) return happen / not_happen;
    return happen > 0.0 ? 1e12 : config_.likelihood_fallback;
  }
  const double total = happen + not_happen;
  if (!(total > 0.0)) return config_.likelihood_fallback;
  return happen / total;
}

StepInference Recognizer::infer(std::span<const SensorReading> readings) {
  for (const auto& r : readings) readings_[idx(r.attribute)] = r.value;
  return reinfer(std::vector<SensorReading>(readings.begin(), readings.end()));
}

StepInference Recognizer::reinfer(std::vector<SensorReading> notification) const {
  const Domain& d = *domain_;
  StepInference out;
  out.notification = std::move(notification);
  std::vector<double> prior(d.steps.size(), 0.0);
  std::vector<double> pending(d.steps.size(), 0.0);
  std::vector<bool> candidate(d.steps.size(), false);
  // §2.4: pending-set mass plus a chance for every unstarted goal to begin.
  // Nothing reported (every update missed): no evidence that a new goal began,
  // so only the explanations' pending steps may have happened.
  bool any_pending = false;
  for (const auto& e : explanations_) any_pending = any_pending || !e.pending.empty();
  const bool silent = config_.silent_step_continues && out.notification.empty() && any_pending &&
                      !(explanations_.size() == 1 && explanations_.front().forest.empty());
  for (const auto& e : explanations_) {
    for (const auto& p : e.pending) {
      prior[idx(p.step)] += p.weight;
      pending[idx(p.step)] += p.weight;
      candidate[idx(p.step)] = true;
    }
    if (silent) continue;
    for (std::size_t g = 0; g < d.goals.size(); ++g) {
      if (e.ongoing & (std::uint64_t{1} << g)) continue;
      const auto& starts = d.methods[idx(d.goals[g])].start_steps;
      const double share = e.probability / static_cast<double>(e.pending.size() + starts.size());
      for (auto s : starts) {
        prior[idx(s)] += share;
        candidate[idx(s)] = true;
      }
    }
  }
  double explained = 0.0;
  double best_prior = -1.0, best_pending = -1.0;
  for (std::size_t s = 0; s < d.steps.size(); ++s) {
    if (!candidate[s]) continue;
    const double lr = likelihood_ratio(static_cast<StepId>(s));
    out.candidates.push_back(static_cast<StepId>(s));
    out.prior.push_back(prior[s]);
    out.pending_mass.push_back(pending[s]);
    out.likelihood_ratio.push_back(lr);
    out.posterior.push_back(prior[s] * lr);
    explained += prior[s] * lr;
    if (prior[s] > best_prior) {
      best_prior = prior[s];
      out.highest_prior = static_cast<StepId>(s);
    }
    if (pending[s] > best_pending) {
      best_pending = pending[s];
      out.most_expected = static_cast<StepId>(s);
    }
  }
  if (!(best_pending > 0.0)) out.most_expected = out.highest_prior;
  out.other_happen = 1.0 - explained;
  if (config_.likelihood_odds) {
    // otherHappen keeps its research definition (for traces and the threshold test).
    double research = 0.0;
    for (std::size_t i = 0; i < out.candidates.size(); ++i) {
      const double odds = out.likelihood_ratio[i];
      research += out.prior[i] * (odds >= 1e12 ? 1.0 : odds / (1.0 + odds));
    }
    out.other_happen = 1.0 - research;
  }
  if (config_.normalise_posterior && explained > 0.0)
    for (auto& p : out.posterior) p /= explained;
  if (config_.wrong_step_test == WrongStepTest::threshold) {
    out.wrong_step_suspected = out.other_happen > config_.wrong_step_threshold;
  } else {
    // Sensors miss updates but do not invent them: a reported value that no
    // candidate step produces is evidence of a step outside the explanations,
    // whatever the reliability. A step with a missed update is still explained.
    // A candidate explains a reading only if the belief lets it apply (a
    // repeated step reports a value its precondition rules out).
    std::vector<bool> can_apply(out.candidates.size(), false);
    for (std::size_t i = 0; i < out.candidates.size(); ++i) {
      double p = 1.0;
      for (const auto& c : d.steps[idx(out.candidates[i])].precondition) {
        double q = 0.0;
        for (auto v : c.allowed) q += belief(c.attribute, v);
        p *= q;
      }
      can_apply[i] = p >= config_.explained_precondition;
    }
    // ... and only with a fair share of the prior: a reading that only an
    // unlikely explanation expects is better explained as a mistake in the
    // likely one.
    double prior_total = 0.0;
    for (double p : out.prior) prior_total += p;
    out.wrong_step_suspected = out.candidates.empty();
    for (const auto& r : out.notification) {
      double share = 0.0;
      for (std::size_t i = 0; i < out.candidates.size(); ++i) {
        const Effect* e = d.steps[idx(out.candidates[i])].effect_on(r.attribute);
        if (can_apply[i] && e && e->value == r.value) share += out.prior[i];
      }
      if (!(share > 0.0) || share < config_.explained_share * prior_total) out.wrong_step_suspected = true;
    }
  }
  return out;
}

void Recognizer::complete(const StepInference& inference) {
  if (inference.wrong_step_suspected) {
    complete_as_wrong_step(inference);
    return;
  }
  wrong_step_handled_ = false;
  bad_sensors_.clear();
  expand(inference);
  finish_step();
}

void Recognizer::complete_as_wrong_step(const StepInference& inference) {
  wrong_step_handled_ = true;
  repair_wrong_step(inference);
  finish_step();
}

// Branch probabilities of a method on the current belief (§2.2): the product of
// the beliefs in each branch precondition, normalised over branches.
std::vector<double> Recognizer::branch_probabilities(MethodId m) const {
  const auto& branches = domain_->methods[idx(m)].branches;
  std::vector<double> p(branches.size(), 1.0);
  double sum = 0.0;
  for (std::size_t b = 0; b < branches.size(); ++b) {
    for (const auto& c : branches[b].precondition) {
      double q = 0.0;
      for (auto v : c.allowed) q += belief(c.attribute, v);
      p[b] *= q;
    }
    sum += p[b];
  }
  if (sum > 0.0)
    for (auto& x : p) x /= sum;
  return p;
}

// §2.10: completeness bottom-up, readiness top-down, then every way of
// expanding the ready method leaves (one Decomposition each).
void Recognizer::update_net(TaskNet& net) const {
  const Domain& d = *domain_;
  TaskTree& tree = net.tree;
  net.open_tasks.clear();
  net.pending_union.clear();
  const auto order = tree.preorder();
  for (auto it = order.rbegin(); it != order.rend(); ++it) {
    TreeNode& n = tree.node(*it);
    if (n.first_child == no_node) continue;
    bool all = true;
    for (NodeIndex c = n.first_child; c != no_node; c = tree.node(c).next_sibling) all = all && tree.node(c).complete;
    n.complete = all;
  }
  net.decompositions.clear();
  if (tree.node(tree.root()).complete) {
    net.complete = true;
    return;
  }
  net.complete = false;

  auto after_of = [&](const TaskTree& t, NodeIndex i) -> const std::vector<std::int32_t>* {
    const TreeNode& n = t.node(i);
    if (n.parent == no_node) return nullptr;
    const TreeNode& p = t.node(n.parent);
    const auto& method = d.methods[idx(d.method_of_task(p.task))];
    return &method.branches[idx(p.branch)].subtasks[idx(n.slot)].after;
  };

  tree.node(tree.root()).ready = true;
  for (auto i : order) {
    if (i == tree.root()) continue;
    TreeNode& n = tree.node(i);
    const auto* after = after_of(tree, i);
    if (after == nullptr || after->empty()) {
      n.ready = tree.node(n.parent).ready;
      continue;
    }
    bool ready = true;
    for (auto slot : *after) {
      const NodeIndex pred = tree.sibling_at(i, static_cast<std::int16_t>(slot));
      if (pred == no_node) continue;
      TreeNode& p = tree.node(pred);
      // The research code forces a predecessor that is not ready to incomplete.
      if (!p.ready) p.complete = false;
      ready = ready && p.complete;
    }
    tree.node(i).ready = ready;
  }

  std::deque<std::pair<TaskTree, double>> queue;
  queue.emplace_back(tree, 1.0);
  while (!queue.empty()) {
    // Not a structured binding: clang 14 (the fuzz build) cannot capture one in a lambda.
    auto front = std::move(queue.front());
    queue.pop_front();
    TaskTree& t = front.first;
    const double factor = front.second;
    NodeIndex expandable = no_node;
    const auto leaves = t.leaves();
    for (auto leaf : leaves) {
      const TreeNode& n = t.node(leaf);
      if (n.ready && !n.complete && !d.is_step(n.task)) {
        expandable = leaf;
        break;
      }
    }
    if (expandable == no_node) {
      Decomposition dec;
      dec.branch_factor = factor;
      for (auto leaf : leaves) {
        const TreeNode& n = t.node(leaf);
        if (n.ready && !n.complete && d.is_step(n.task) && !contains(dec.pending, n.task)) dec.pending.push_back(n.task);
      }
      t.for_each_preorder([&](NodeIndex i) {
        const TreeNode& n = t.node(i);
        if (!n.complete && n.ready) net.open_tasks.push_back(n.task);
      });
      net.pending_union.insert(net.pending_union.end(), dec.pending.begin(), dec.pending.end());
      dec.tree = std::move(t);
      net.decompositions.push_back(std::move(dec));
      continue;
    }
    const MethodId m = d.method_of_task(t.node(expandable).task);
    const auto probs = branch_probabilities(m);
    const auto& branches = d.methods[idx(m)].branches;
    for (std::size_t b = 0; b < branches.size(); ++b) {
      TaskTree copy = t;
      copy.node(expandable).branch = static_cast<std::int16_t>(b);
      const auto& subs = branches[b].subtasks;
      for (std::size_t k = 0; k < subs.size(); ++k)
        copy.add_child(expandable, subs[k].task, static_cast<std::int16_t>(k), subs[k].after.empty());
      queue.emplace_back(std::move(copy), factor * probs[b]);
    }
  }
  for (auto* list : {&net.open_tasks, &net.pending_union}) {
    std::sort(list->begin(), list->end());
    list->erase(std::unique(list->begin(), list->end()), list->end());
  }
}

TaskNet Recognizer::finish_net(MethodId goal, TaskTree tree, double expand_probability, std::vector<StepId> executed) const {
  TaskNet net;
  net.goal = goal;
  net.tree = std::move(tree);
  net.expand_probability = expand_probability;
  net.executed = std::move(executed);
  for (auto s : net.executed) record_effects(*domain_, s, net.effects);
  update_net(net);
  return net;
}

// §2.7 bottom-up: every tree from step s up to a goal, one per combination of
// parent and branch, weighted by the branch probabilities on the current belief.
std::vector<Recognizer::BuiltNet> Recognizer::build_bottom_up(StepId s) const {
  const Domain& d = *domain_;
  std::vector<BuiltNet> out;
  std::deque<std::pair<TaskTree, double>> queue;
  queue.emplace_back(TaskTree(s, true), 1.0);
  while (!queue.empty()) {
    auto [tree, weight] = std::move(queue.front());
    queue.pop_front();
    const TaskId top = tree.node(tree.root()).task;
    const auto& parents = d.parents[idx(top)];
    if (parents.empty()) {
      if (d.is_step(top)) continue;
      const MethodId m = d.method_of_task(top);
      if (!d.methods[idx(m)].goal) continue;
      if (config_.start_goals_only && !contains(d.methods[idx(m)].start_steps, s)) continue;
      out.push_back({goal_index(m), std::make_shared<const TaskNet>(finish_net(m, std::move(tree), weight, {s}))});
      continue;
    }
    for (auto m : parents) {
      const auto probs = branch_probabilities(m);
      const auto& branches = d.methods[idx(m)].branches;
      for (std::size_t b = 0; b < branches.size(); ++b) {
        const auto slot = branches[b].slot_of(top);
        if (!slot) continue;
        TaskTree grown = tree;
        grown.add_root_above(d.task_of_method(m), static_cast<std::int16_t>(b), static_cast<std::int16_t>(*slot));
        const auto& subs = branches[b].subtasks;
        for (std::size_t k = 0; k < subs.size(); ++k)
          if (static_cast<std::int32_t>(k) != *slot)
            grown.add_child(grown.root(), subs[k].task, static_cast<std::int16_t>(k), false);
        queue.emplace_back(std::move(grown), weight * probs[b]);
      }
    }
  }
  return out;
}

void Recognizer::expand(const StepInference& inf) {
  const Domain& d = *domain_;
  const std::size_t old_count = explanations_.size();
  std::vector<Explanation> next;
  const double dt = config_.delete_trigger;

  // Part 1 (§2.7), on the belief before the world update: start new goals.
  std::vector<bool> started_goal(old_count, false);  // part 1 began a goal from this explanation
  std::vector<std::vector<BuiltNet>> built(d.steps.size());
  std::vector<bool> built_done(d.steps.size(), false);
  for (std::size_t x = 0; x < old_count; ++x) {
    const Explanation& old = explanations_[x];
    for (std::size_t c = 0; c < inf.candidates.size(); ++c) {
      const StepId s = inf.candidates[c];
      const double p = inf.posterior[c];
      if (!(p > 0.0)) continue;
      bool starts_unstarted_goal = false;
      for (std::size_t g = 0; g < d.goals.size() && !starts_unstarted_goal; ++g)
        if (!(old.ongoing & (std::uint64_t{1} << g)) && contains(d.methods[idx(d.goals[g])].start_steps, s))
          starts_unstarted_goal = true;
      if (!starts_unstarted_goal) continue;
      if (!built_done[idx(s)]) {
        built[idx(s)] = build_bottom_up(s);
        built_done[idx(s)] = true;
      }
      std::uint64_t used = old.ongoing;
      for (const auto& b : built[idx(s)]) {
        const std::uint64_t bit = std::uint64_t{1} << b.goal_index;
        if (used & bit) continue;  // only the first tree per goal (B5), never an ongoing goal
        used |= bit;
        const double prob = p * b.net->expand_probability * old.probability;
        if (!(prob > dt)) continue;
        started_goal[x] = true;
        Explanation e;
        e.probability = prob;
        e.ongoing = old.ongoing;
        e.finished = old.finished;
        if (b.net->complete) {
          e.forest = old.forest;
          e.ongoing &= ~bit;
          e.finished |= bit;
        } else {
          for (const auto& net : old.forest) {
            if (net->executed.empty()) e.ongoing &= ~(std::uint64_t{1} << goal_index(net->goal));
            else e.forest.push_back(net);
          }
          e.forest.push_back(b.net);
          e.ongoing |= bit;
        }
        next.push_back(std::move(e));
      }
    }
  }

  // A step that starts a goal may instead have been a mistake (a repeated
  // step): keep each such old explanation as it was, with the mistake
  // probability, so a goal wrongly started here can lose to the explanations
  // that ignore it as later steps fail to continue it.
  if (config_.mistake_probability > 0.0)
    for (std::size_t x = 0; x < old_count; ++x) {
      if (!started_goal[x] || explanations_[x].forest.empty()) continue;
      const double prob = explanations_[x].probability * config_.mistake_probability;
      if (!(prob > dt)) continue;
      Explanation e = explanations_[x];
      e.probability = prob;
      next.push_back(std::move(e));
    }

  update_world_belief(inf);

  // Part 2 (§2.9), on the updated belief: continue ongoing goals.
  const double keep = 1.0 - config_.nothing_probability;
  double weight_sum = 0.0;
  for (double w : inf.posterior) weight_sum += w;
  for (std::size_t x = 0; x < old_count; ++x) {
    const Explanation& old = explanations_[x];
    for (std::size_t c = 0; c < inf.candidates.size(); ++c) {
      const StepId s = inf.candidates[c];
      // F/B weight by the normalised posterior of §2.8; W by the raw posterior.
      const double p = !config_.normalise_posterior ? inf.posterior[c]
                       : weight_sum > 0.0          ? inf.posterior[c] / weight_sum * keep
                                                   : 0.0;
      if (!(p > 0.0)) continue;
      for (std::size_t j = 0; j < old.forest.size(); ++j) {
        const TaskNet& net = *old.forest[j];
        for (const auto& dec : net.decompositions) {
          if (!contains(dec.pending, s)) continue;
          const double prob = p * dec.branch_factor * old.probability;
          if (!(prob > dt)) continue;
          TaskTree tree = dec.tree;
          for (auto leaf : tree.leaves()) {
            TreeNode& n = tree.node(leaf);
            if (n.task == s && n.ready && !n.complete) {
              n.complete = true;
              break;
            }
          }
          std::vector<StepId> executed = net.executed;
          executed.push_back(s);
          auto grown = std::make_shared<const TaskNet>(finish_net(net.goal, std::move(tree), dec.branch_factor, std::move(executed)));
          Explanation e;
          e.probability = prob;
          e.ongoing = old.ongoing;
          e.finished = old.finished;
          e.forest.reserve(old.forest.size());
          for (std::size_t k = 0; k < old.forest.size(); ++k)
            if (k != j) e.forest.push_back(old.forest[k]);
          if (grown->complete) {
            e.ongoing &= ~(std::uint64_t{1} << goal_index(net.goal));
            e.finished |= std::uint64_t{1} << goal_index(net.goal);
          }
          else e.forest.push_back(std::move(grown));
          next.push_back(std::move(e));
        }
      }
    }
  }
  explanations_ = std::move(next);
}

// §2.8: factored update of the attributes some candidate step affects. The
// step weights are the normalised posterior (W: the prior), with a small
// probability that nothing happened.
void Recognizer::update_world_belief(const StepInference& inf) {
  const Domain& d = *domain_;
  const auto& weights = config_.world_update_from_prior ? inf.prior : inf.posterior;
  double sum = 0.0;
  for (double w : weights) sum += w;
  const double eps = config_.nothing_probability;
  std::vector<double> pi(weights.size(), 0.0);
  if (sum > 0.0)
    for (std::size_t i = 0; i < weights.size(); ++i) pi[i] = weights[i] / sum * (1.0 - eps);

  std::vector<bool> touched(d.attributes.size(), false);
  for (auto s : inf.candidates)
    for (const auto& e : d.steps[idx(s)].effect) touched[idx(e.attribute)] = true;

  const double cs = config_.cond_satisfy, cn = config_.cond_not_satisfy;
  std::vector<double> updated;
  for (std::size_t a = 0; a < d.attributes.size(); ++a) {
    if (!touched[a]) continue;
    const auto attr = static_cast<AttributeId>(a);
    const auto m = marginal(attr);
    updated.assign(m.size(), 0.0);
    // Mass of the steps that leave this attribute alone (and of "nothing").
    double unchanged = eps;
    for (std::size_t i = 0; i < inf.candidates.size(); ++i)
      if (d.steps[idx(inf.candidates[i])].effect_on(attr) == nullptr) unchanged += pi[i];
    double total = 0.0;
    for (std::size_t x = 0; x < m.size(); ++x) {
      double mix = unchanged * (cn + (cs - cn) * m[x]);
      for (std::size_t i = 0; i < inf.candidates.size(); ++i) {
        const Step& step = d.steps[idx(inf.candidates[i])];
        const Effect* e = step.effect_on(attr);
        if (e == nullptr) continue;
        double from = 0.0;
        if (e->value == static_cast<ValueId>(x)) {
          const Condition* c = step.condition_on(attr);
          for (std::size_t y = 0; y < m.size(); ++y)
            if (c == nullptr || c->allows(static_cast<ValueId>(y))) from += m[y];
          mix += pi[i] * (cn + (cs - cn) * from);
        } else {
          mix += pi[i] * cn;
        }
      }
      updated[x] = observation_likelihood(attr, static_cast<ValueId>(x)) * mix;
      total += updated[x];
    }
    if (!(total > 0.0)) continue;
    double* out = marginals_.data() + d.value_offset[a];
    for (std::size_t x = 0; x < m.size(); ++x) out[x] = updated[x] / total;
  }
}

// §2.13: a wrong step. Check the sensors, then undo in every explanation the
// earlier steps whose effects the new readings contradict, and move the world
// belief toward the repaired values. No explanation is expanded.
void Recognizer::repair_wrong_step(const StepInference& inf) {
  const Domain& d = *domain_;
  bad_sensors_.clear();
  for (auto s : inf.candidates) {
    const auto& effects = d.steps[idx(s)].effect;
    if (effects.size() < inf.notification.size()) continue;
    for (const auto& e : effects) {
      const double r = reliability_[idx(e.attribute)];
      if (r < 0.0) continue;
      if (config_.ignore_half_reliability && r == 0.5) continue;
      if (r < config_.bad_sensor_below && std::find(bad_sensors_.begin(), bad_sensors_.end(), e.attribute) == bad_sensors_.end())
        bad_sensors_.push_back(e.attribute);
    }
  }
  std::sort(bad_sensors_.begin(), bad_sensors_.end());

  // score[(attribute, value)] = sum of the probabilities of explanations proposing it.
  std::vector<double> score(idx(d.value_count), 0.0);
  std::vector<bool> proposed(idx(d.value_count), false);
  std::vector<bool> mine(idx(d.value_count), false);

  for (auto& e : explanations_) {
    bool repaired_any = false;
    std::fill(mine.begin(), mine.end(), false);
    for (auto& net_ptr : e.forest) {
      const TaskNet& net = *net_ptr;
      std::vector<StepId> affected;
      for (const auto& r : inf.notification) {
        for (const auto& rec : net.effects)
          if (rec.attribute == r.attribute && rec.value != r.value && !contains(affected, rec.step)) affected.push_back(rec.step);
      }
      if (affected.empty()) continue;
      TaskTree tree = net.tree;
      std::deque<NodeIndex> queue;
      for (auto s : affected) {
        const NodeIndex n = tree.find(s);
        if (n != no_node && tree.node(n).complete) queue.push_back(n);
      }
      const bool changed = config_.repair_incomplete_nodes || !queue.empty();
      while (!queue.empty()) {
        const NodeIndex n = queue.front();
        queue.pop_front();
        tree.node(n).complete = false;
        for (NodeIndex up = tree.node(n).parent; up != no_node && tree.node(up).complete; up = tree.node(up).parent)
          tree.node(up).complete = false;
        const TreeNode& node = tree.node(n);
        if (node.parent == no_node) continue;
        const TreeNode& parent = tree.node(node.parent);
        const auto& sub = d.methods[idx(d.method_of_task(parent.task))].branches[idx(parent.branch)].subtasks[idx(node.slot)];
        for (auto slot : sub.before) {
          const NodeIndex succ = tree.sibling_at(n, static_cast<std::int16_t>(slot));
          if (succ == no_node) continue;
          tree.node(succ).ready = false;
          tree.node(succ).complete = false;
          tree.remove_children(succ);
          queue.push_back(succ);
        }
      }
      if (!changed) continue;
      std::vector<StepId> kept;
      for (auto s : net.executed) {
        const NodeIndex n = tree.find(s);
        if (n != no_node && tree.node(n).complete) kept.push_back(s);
      }
      auto repaired = std::make_shared<TaskNet>(finish_net(net.goal, std::move(tree), net.expand_probability, std::move(kept)));
      // Repair map: every attribute of the old summary, at its repaired value.
      for (const auto& old_rec : net.effects) {
        ValueId value = old_rec.value;
        auto it = std::find_if(repaired->effects.begin(), repaired->effects.end(),
                               [&](const EffectRecord& r) { return r.attribute == old_rec.attribute; });
        if (it != repaired->effects.end()) {
          value = it->value;
        } else {
          const auto n = d.attributes[idx(old_rec.attribute)].values.size();
          if (n < 2) continue;
          value = old_rec.value == 0 ? 1 : 0;  // the first other value (binary attributes)
        }
        mine[idx(d.value_offset[idx(old_rec.attribute)] + value)] = true;
      }
      net_ptr = std::move(repaired);
      repaired_any = true;
    }
    if (!repaired_any) continue;
    e.pending_stale = true;
    for (std::size_t k = 0; k < mine.size(); ++k)
      if (mine[k]) {
        score[k] += e.probability;
        proposed[k] = true;
      }
  }

  double mass = 0.0;  // scores are shares of the explanations' total mass
  for (const auto& e : explanations_) mass += e.probability;
  for (std::size_t a = 0; a < d.attributes.size(); ++a) {
    const auto n = d.attributes[a].values.size();
    for (std::size_t v = 0; v < n; ++v) {
      const std::size_t k = idx(d.value_offset[a]) + v;
      if (!proposed[k]) continue;
      const double s = std::clamp(mass > 0.0 ? score[k] / mass : 0.0, 0.0, 1.0);
      if (config_.repair_threshold && !(s > *config_.repair_threshold)) continue;
      double* m = marginals_.data() + d.value_offset[a];
      if (config_.repair_mixes_belief) {
        // The explanations that propose nothing for this attribute keep their
        // belief: a repair by an unlikely explanation moves it a little.
        for (std::size_t w = 0; w < n; ++w) m[w] = (w == v ? s : 0.0) + (1.0 - s) * m[w];
        continue;
      }
      double others = 0.0;
      for (std::size_t w = 0; w < n; ++w)
        if (w != v) others += m[w];
      for (std::size_t w = 0; w < n; ++w) {
        if (w == v) continue;
        m[w] = others > 0.0 ? m[w] / others * (1.0 - s) : (1.0 - s) / static_cast<double>(n - 1);
      }
      m[v] = s;
    }
  }
}

void Recognizer::reset_pending_weights(Explanation& e) const {
  const double w = e.pending.empty() ? 0.0 : e.probability / static_cast<double>(e.pending.size());
  for (auto& p : e.pending) p.weight = w;
}

// §2.11 and §2.12: normalise, rebuild stale pending sets, summarise.
void Recognizer::finish_step() {
  const Domain& d = *domain_;
  summary_ = StepSummary{};
  if (explanations_.empty()) {
    // Nothing could explain the step (research code: all outputs 0 from here
    // on). Start over from the prior rather than go blind.
    initialise();
    summary_.restarted = true;
    summary_.wrong_step_handled = wrong_step_handled_;
    return;
  }
  if (config_.max_explanations > 0 && explanations_.size() > static_cast<std::size_t>(config_.max_explanations)) {
    // Keep the K most probable (stable: ties keep their order).
    std::stable_sort(explanations_.begin(), explanations_.end(),
                     [](const Explanation& a, const Explanation& b) { return a.probability > b.probability; });
    explanations_.resize(static_cast<std::size_t>(config_.max_explanations));
  }
  double total = 0.0;
  for (const auto& e : explanations_) total += e.probability;
  if (total > 0.0)
    for (auto& e : explanations_) e.probability /= total;

  std::vector<bool> mark(d.steps.size(), false);
  for (auto& e : explanations_) {
    if (e.pending_stale) {
      std::fill(mark.begin(), mark.end(), false);
      for (const auto& net : e.forest)
        for (auto s : net->pending_union) mark[idx(s)] = true;
      if (std::find(mark.begin(), mark.end(), true) == mark.end()) {
        for (std::size_t g = 0; g < d.goals.size(); ++g)
          if (!(e.ongoing & (std::uint64_t{1} << g)))
            for (auto s : d.methods[idx(d.goals[g])].start_steps) mark[idx(s)] = true;
      }
      e.pending.clear();
      for (std::size_t s = 0; s < mark.size(); ++s)
        if (mark[s]) e.pending.push_back({static_cast<StepId>(s), 0.0});
      e.pending_stale = false;
    }
    reset_pending_weights(e);
  }

  summary_.goal_probability.assign(d.goals.size(), 0.0);
  summary_.next_step_probability.assign(d.steps.size(), 0.0);
  // Each explanation adds its mass once per open task (§2.12); a stamp per task
  // avoids clearing a table for every explanation.
  std::vector<std::size_t> stamp(idx(d.task_count()), 0);
  std::vector<double> mass(idx(d.task_count()), 0.0);
  std::size_t k = 0;
  for (const auto& e : explanations_) {
    ++k;
    for (const auto& net : e.forest)
      for (auto t : net->open_tasks)
        if (stamp[idx(t)] != k) {
          stamp[idx(t)] = k;
          mass[idx(t)] += e.probability;
        }
  }
  for (std::size_t s = 0; s < d.steps.size(); ++s) summary_.next_step_probability[s] = mass[s];
  summary_.finished_probability.assign(d.goals.size(), 0.0);
  for (const auto& e : explanations_)
    for (std::size_t g = 0; g < d.goals.size(); ++g)
      if (e.finished & (std::uint64_t{1} << g)) summary_.finished_probability[g] += e.probability;
  for (std::size_t g = 0; g < d.goals.size(); ++g) summary_.goal_probability[g] = mass[idx(d.task_of_method(d.goals[g]))];
  summary_.explanation_count = explanations_.size();
  summary_.wrong_step_handled = wrong_step_handled_;
  summary_.bad_sensors = bad_sensors_;
}

Recognizer Recognizer::restricted_to(std::size_t index) const {
  Recognizer out(*this, std::vector<Explanation>{explanations_.at(index)});
  out.explanations_.front().probability = 1.0;
  reset_pending_weights(out.explanations_.front());
  return out;
}

Recognizer::Recognizer(const Recognizer& other, std::vector<Explanation> explanations)
    : domain_(other.domain_),
      config_(other.config_),
      nominal_reliability_(other.nominal_reliability_),
      marginals_(other.marginals_),
      readings_(other.readings_),
      reliability_(other.reliability_),
      explanations_(std::move(explanations)),
      summary_(other.summary_),
      wrong_step_handled_(other.wrong_step_handled_),
      bad_sensors_(other.bad_sensors_) {}

std::vector<double> Recognizer::expected_next_steps() const {
  std::vector<double> out(domain_->steps.size(), 0.0);
  double total = 0.0;
  for (const auto& e : explanations_)
    for (const auto& p : e.pending) {
      out[idx(p.step)] += p.weight;
      total += p.weight;
    }
  if (total > 0.0)
    for (auto& x : out) x /= total;
  return out;
}

std::size_t Recognizer::approximate_bytes() const {
  std::size_t bytes = sizeof(*this) + marginals_.capacity() * sizeof(double) + readings_.capacity() * sizeof(ValueId) +
                      reliability_.capacity() * sizeof(double);
  std::vector<const TaskNet*> seen;
  for (const auto& e : explanations_) {
    bytes += sizeof(Explanation) + e.forest.capacity() * sizeof(TaskNetPtr) + e.pending.capacity() * sizeof(PendingStep);
    for (const auto& net : e.forest) {
      if (std::find(seen.begin(), seen.end(), net.get()) != seen.end()) continue;
      seen.push_back(net.get());
      bytes += sizeof(TaskNet) + 16 /* control block */ + net->tree.size() * sizeof(TreeNode) +
               net->executed.capacity() * sizeof(StepId) + net->effects.capacity() * sizeof(EffectRecord);
      for (const auto& dec : net->decompositions)
        bytes += sizeof(Decomposition) + dec.tree.size() * sizeof(TreeNode) + dec.pending.capacity() * sizeof(StepId);
    }
  }
  return bytes;
}

}  // namespace d4gr
