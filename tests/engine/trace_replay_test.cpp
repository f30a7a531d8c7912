// The paper preset replays the research code's HTN traces step by step
// (tests/engine/traces, translated by tools/translate_traces.py): goal and
// next-step masses and otherHappen within 1e-3, explanation counts exactly.
// tests/tools/replay_traces.py checks the same through d4gr-eval --trace.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "d4gr/api/domain_json.hpp"
#include "d4gr/evaluation.hpp"

namespace d4gr {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::vector<std::string> trace_files() {
  std::vector<std::string> out;
  for (const char* domain : {"kitchen", "blocks"})
    for (const auto& e : fs::directory_iterator(fs::path(D4GR_SOURCE_DIR "/tests/engine/traces") / domain))
      if (e.path().extension() == ".json") out.push_back(fs::relative(e.path(), D4GR_SOURCE_DIR "/tests/engine/traces").string());
  std::sort(out.begin(), out.end());
  return out;
}

class PaperTrace : public ::testing::TestWithParam<std::string> {};

TEST_P(PaperTrace, MatchesEveryStep) {
  std::ifstream in(D4GR_SOURCE_DIR "/tests/engine/traces/" + GetParam());
  const json doc = json::parse(in);
  const std::string name = doc.at("domain");
  auto loaded = api::load_domain_file(D4GR_SOURCE_DIR "/domains/" + name + ".json");
  ASSERT_TRUE(std::holds_alternative<std::shared_ptr<const Domain>>(loaded));
  const auto domain = std::get<std::shared_ptr<const Domain>>(loaded);
  auto parsed = api::parse_scenario(doc.at("scenario").dump(), *domain);
  ASSERT_TRUE(std::holds_alternative<Scenario>(parsed)) << std::get<api::LoadError>(parsed).summary();

  std::vector<TraceStep> steps;
  EvalSettings s;
  s.session.recognition = RecognitionConfig::paper();
  s.noise = NoiseMode::scripted;
  s.trials = 1;
  s.on_step = [&](const TraceStep& t) { steps.push_back(t); };
  evaluate_case(domain, std::get<Scenario>(parsed), PolicyKind::htn, doc.at("reliability").get<double>(), s, [] { return 0.0; });

  const auto& expected = doc.at("expected");
  ASSERT_EQ(steps.size(), expected.size());
  const double tol = 1e-3;
  for (std::size_t t = 0; t < steps.size(); ++t) {
    SCOPED_TRACE("step " + std::to_string(t));
    const auto& want = expected[t];
    const auto& got = steps[t];
    EXPECT_EQ(got.explanations, want.at("explanations").get<std::size_t>());
    EXPECT_NEAR(got.other_happen, want.at("other_happen").get<double>(), tol);
    for (std::size_t g = 0; g < domain->goals.size(); ++g) {
      const auto& goal = domain->methods[static_cast<std::size_t>(domain->goals[g])].name;
      EXPECT_NEAR(got.goals[g], want.at("goals").value(goal, 0.0), tol) << goal;
    }
    for (std::size_t k = 0; k < domain->steps.size(); ++k) {
      const auto& step = domain->steps[k].name;
      EXPECT_NEAR(got.next[k], want.at("next").value(step, 0.0), tol) << step;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Research, PaperTrace, ::testing::ValuesIn(trace_files()),
                         [](const ::testing::TestParamInfo<std::string>& info) {
                           std::string n = info.param;
                           for (auto& c : n)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return n;
                         });

}  // namespace
}  // namespace d4gr
