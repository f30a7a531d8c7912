// The default recognition preset against the paper's (issue 10): accuracy that
// does not depend on the reliability setting, at least the paper's accuracy
// under noise, and recovery from a single missed sensor update. Every run is
// the evaluation's own loop (evaluate_case) on the shipped domains.
#include <gtest/gtest.h>

#include "d4gr/api/domain_json.hpp"
#include "d4gr/evaluation.hpp"
#include "d4gr/simulator.hpp"

namespace d4gr {
namespace {

struct Loaded {
  std::shared_ptr<const Domain> domain;
  std::vector<Scenario> scenarios;
};

Loaded load(const std::string& name) {
  auto loaded = api::load_domain_file(D4GR_SOURCE_DIR "/domains/" + name + ".json");
  if (auto* err = std::get_if<api::LoadError>(&loaded)) ADD_FAILURE() << err->summary();
  Loaded out{std::get<std::shared_ptr<const Domain>>(loaded), {}};
  out.scenarios = api::load_scenario_dir(D4GR_SOURCE_DIR "/domains/scenarios/" + name, *out.domain);
  return out;
}

EvalSettings settings(RecognitionConfig preset, NoiseMode noise, int trials) {
  EvalSettings s;
  s.session.recognition = preset;
  s.noise = noise;
  s.trials = trials;
  return s;
}

const Clock no_clock = [] { return 0.0; };

struct Accuracy {
  double goal = 0.0, plan = 0.0;
};

// Mean over the domain's cases, as Table II of the paper.
Accuracy htn_accuracy(const Loaded& l, const EvalSettings& s, double r) {
  Accuracy a;
  for (const auto& sc : l.scenarios) {
    const auto res = evaluate_case(l.domain, sc, PolicyKind::htn, r, s, no_clock);
    a.goal += res.goal_accuracy;
    a.plan += res.plan_accuracy;
  }
  a.goal /= static_cast<double>(l.scenarios.size());
  a.plan /= static_cast<double>(l.scenarios.size());
  return a;
}

TEST(World, ScriptedNoiseMissesExactlyTheListedSensors) {
  const auto l = load("kitchen");
  const Domain& d = *l.domain;
  const StepId rinse = *d.find_step("rinse_hand");
  const AttributeId dirty = *d.find_attribute("hand_1.dirty");
  World scripted(l.domain, 0.5, 1, NoiseMode::scripted);
  const std::vector<AttributeId> missed{dirty};
  const auto readings = scripted.execute(rinse, missed);
  EXPECT_EQ(readings.size(), d.steps[static_cast<std::size_t>(rinse)].effect.size() - 1);
  for (const auto& r : readings) EXPECT_NE(r.attribute, dirty);
  World none(l.domain, 0.5, 1, NoiseMode::none);
  EXPECT_EQ(none.execute(rinse, missed).size(), d.steps[static_cast<std::size_t>(rinse)].effect.size());
}

TEST(DefaultPreset, NoiseFreeAccuracyDoesNotDependOnTheReliabilitySetting) {
  for (const char* name : {"kitchen", "blocks"}) {
    const auto l = load(name);
    const auto s = settings(RecognitionConfig::standard(), NoiseMode::none, 1);
    const Accuracy reference = htn_accuracy(l, s, 0.999);
    for (double r : {0.9, 0.95, 0.99}) {
      const Accuracy a = htn_accuracy(l, s, r);
      EXPECT_NEAR(a.goal, reference.goal, 0.02) << name << " r=" << r;
      EXPECT_NEAR(a.plan, reference.plan, 0.02) << name << " r=" << r;
    }
  }
}

TEST(DefaultPreset, UnderNoiseAtLeastAsAccurateAsThePaper) {
  for (const char* name : {"kitchen", "blocks"}) {
    const auto l = load(name);
    const Accuracy paper = htn_accuracy(l, settings(RecognitionConfig::paper(), NoiseMode::random, 10), 0.8);
    const Accuracy ours = htn_accuracy(l, settings(RecognitionConfig::standard(), NoiseMode::random, 10), 0.8);
    EXPECT_GE(ours.goal, paper.goal) << name;
    EXPECT_GE(ours.plan, paper.plan) << name;
  }
}

// Kitchen, r = 0.9: every case, every sensed effect of every step, missed
// alone (also the sensors the domain calls perfect).
struct MissResult {
  int variants = 0, last_right = 0;
  long labelled = 0, labelled_right = 0;
};

MissResult single_misses(const RecognitionConfig& preset) {
  const auto l = load("kitchen");
  const Domain& d = *l.domain;
  MissResult out;
  for (const auto& base : l.scenarios) {
    int last = -1;
    for (std::size_t t = 0; t < base.steps.size(); ++t)
      if (!base.steps[t].goals.empty()) last = static_cast<int>(t);
    for (std::size_t t = 0; t < base.steps.size(); ++t)
      for (const auto& e : d.steps[static_cast<std::size_t>(base.steps[t].step)].effect) {
        const auto& attr = d.attributes[static_cast<std::size_t>(e.attribute)];
        if (!attr.has_sensor) continue;
        Scenario sc = base;
        sc.steps[t].missed = {e.attribute};
        auto s = settings(preset, NoiseMode::scripted, 1);
        bool last_right = false;
        s.on_step = [&](const TraceStep& step) {
          const auto& truth = sc.steps[static_cast<std::size_t>(step.t)];
          if (truth.goals.empty()) return;
          int top = -1;
          double best = 0.0;
          for (std::size_t g = 0; g < step.goals.size(); ++g)
            if (step.goals[g] > best) {
              best = step.goals[g];
              top = static_cast<int>(g);
            }
          const bool right = top >= 0 && std::find(truth.goals.begin(), truth.goals.end(), d.goals[static_cast<std::size_t>(top)]) !=
                                             truth.goals.end();
          ++out.labelled;
          out.labelled_right += right;
          if (step.t == last) last_right = right;
        };
        evaluate_case(l.domain, sc, PolicyKind::htn, 0.9, s, no_clock);
        ++out.variants;
        out.last_right += last_right;
      }
  }
  return out;
}

TEST(DefaultPreset, RecoversFromASingleMissedUpdate) {
  const auto ours = single_misses(RecognitionConfig::standard());
  ASSERT_GT(ours.variants, 200);
  const double last = static_cast<double>(ours.last_right) / ours.variants;
  const double all = static_cast<double>(ours.labelled_right) / static_cast<double>(ours.labelled);
  std::printf("default preset, kitchen r=0.9, %d single-miss variants: last labelled step right %.3f, labelled steps %.3f\n",
              ours.variants, last, all);
  EXPECT_GE(last, 0.90);
  EXPECT_GE(all, 0.85);
  const auto paper = single_misses(RecognitionConfig::paper());
  std::printf("paper preset: last labelled step right %.3f, labelled steps %.3f\n",
              static_cast<double>(paper.last_right) / paper.variants,
              static_cast<double>(paper.labelled_right) / static_cast<double>(paper.labelled));
}

}  // namespace
}  // namespace d4gr
