// Google Benchmark of the engine: one recognition step, and one full D4GR
// decision (belief update + planning), per domain and sensor reliability.
// Each iteration plays a whole scenario from a fresh session, so every step
// of the case is measured; "per step" = time / items (items = steps).
//   ./build/release/bench/engine_bench --benchmark_repetitions=9 --benchmark_report_aggregates_only
#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <string>

#include "d4gr/api/domain_json.hpp"
#include "d4gr/evaluation.hpp"
#include "d4gr/simulator.hpp"

namespace {

using namespace d4gr;

struct Loaded {
  std::shared_ptr<const Domain> domain;
  std::vector<Scenario> scenarios;
};

const Loaded& load(const std::string& name) {
  static std::map<std::string, Loaded> cache;  // benchmark fixture data, read once
  auto it = cache.find(name);
  if (it != cache.end()) return it->second;
  const std::string dir = D4GR_SOURCE_DIR "/domains/";
  auto d = api::load_domain_file(dir + name + ".json");
  Loaded l;
  l.domain = std::get<std::shared_ptr<const Domain>>(d);
  l.scenarios = api::load_scenario_dir(dir + "scenarios/" + name, *l.domain);
  return cache.emplace(name, std::move(l)).first->second;
}

// Plays `case_number` once per iteration with the given policy.
void play(benchmark::State& state, const std::string& domain_name, int case_number, double r, PolicyKind policy, int sims) {
  const Loaded& l = load(domain_name);
  const Scenario* scenario = nullptr;
  for (const auto& s : l.scenarios)
    if (s.case_number == case_number) scenario = &s;
  if (!scenario) {
    state.SkipWithError("no such case");
    return;
  }
  SessionConfig config;
  config.policy = policy;
  config.sensor_reliability = r;
  if (sims >= 0) config.planner.simulations = sims;  // < 0: the shipped default budget
  sims = config.planner.simulations;
  // Pre-draw the sensor readings so the world simulation is not timed.
  World world(l.domain, r, 99);
  std::vector<std::vector<SensorReading>> readings;
  for (const auto& step : scenario->steps) readings.push_back(world.execute(step.step));
  std::size_t bytes = 0;
  for (auto _ : state) {
    Session session(l.domain, config, 7);
    for (std::size_t i = 0; i < readings.size(); ++i) {
      const auto out = session.observe(readings[i]);
      if (out.decision.kind == DecisionKind::ask) session.answer(Answer::yes);
    }
    bytes = session.belief().approximate_bytes();
    benchmark::DoNotOptimize(session.belief().summary().goal_probability.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(readings.size()));
  state.counters["steps"] = static_cast<double>(readings.size());
  state.counters["belief_bytes"] = static_cast<double>(bytes);
  // Seconds per step (printed with an SI prefix, e.g. 25u = 25 microseconds).
  state.counters["time_per_step"] = benchmark::Counter(static_cast<double>(readings.size()) * state.iterations(),
                                                       benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  if (sims > 0)  // planner simulations per second of decision time (recognition included)
    state.counters["planner_sims_per_s"] = benchmark::Counter(
        static_cast<double>(sims) * static_cast<double>(readings.size()) * state.iterations(), benchmark::Counter::kIsRate);
}

void BM_RecognitionStep(benchmark::State& state, std::string domain, int case_number, double r) {
  play(state, domain, case_number, r, PolicyKind::htn, 0);
}
void BM_D4grDecision(benchmark::State& state, std::string domain, int case_number, double r, int sims) {
  play(state, domain, case_number, r, PolicyKind::d4gr, sims);
}

// Kitchen Case 11 (19 steps, two goals, wrong steps); blocks Case 9 (CAPSTONE then HAWK).
BENCHMARK_CAPTURE(BM_RecognitionStep, kitchen_r0.8, std::string("kitchen"), 11, 0.8)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_RecognitionStep, kitchen_r0.99, std::string("kitchen"), 11, 0.99)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_RecognitionStep, blocks_r0.8, std::string("blocks"), 9, 0.8)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_RecognitionStep, blocks_r0.99, std::string("blocks"), 9, 0.99)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_D4grDecision, kitchen_r0.8_sims6, std::string("kitchen"), 11, 0.8, 6)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_D4grDecision, blocks_r0.8_sims6, std::string("blocks"), 9, 0.8, 6)->Unit(benchmark::kMicrosecond);
// The shipped default budget (issue 9: median per step <= 1.5 ms kitchen, <= 3 ms blocks).
BENCHMARK_CAPTURE(BM_D4grDecision, kitchen_r0.8_default, std::string("kitchen"), 11, 0.8, -1)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_D4grDecision, blocks_r0.8_default, std::string("blocks"), 9, 0.8, -1)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_D4grDecision, kitchen_r0.8_sims200, std::string("kitchen"), 11, 0.8, 200)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
