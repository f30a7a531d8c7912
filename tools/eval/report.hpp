// Formatting of evaluation results: the paper's tables (Markdown), CSV, JSON
// and gnuplot figures. Means over cases follow the paper's notebook: a
// category's figure is the mean over its cases; Table II averages all cases of
// a domain.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "d4gr/evaluation.hpp"

namespace d4gr::eval {

struct RunInfo {
  std::uint64_t seed = 0;
  int trials = 0;
  int simulations = 0;
  int max_depth = 0;
  int lookahead_samples = 0;
};

std::string to_tables(const std::vector<CaseResult>& results, const RunInfo& info);
std::string to_csv(const std::vector<CaseResult>& results);
std::string to_json(const std::vector<CaseResult>& results, const RunInfo& info);
// Writes accuracy-versus-reliability PNGs (one per domain and metric) with
// gnuplot, with the tables' bootstrap intervals as error bars. Returns an empty string on success, else what went wrong.
std::string plot(const std::vector<CaseResult>& results, const std::filesystem::path& dir, std::uint64_t seed);

struct SweepRow {
  std::string domain;
  double reliability = 0.0;
  int simulations = 0;
  double goal_accuracy = 0.0, plan_accuracy = 0.0, question_frequency = 0.0, cumulative_reward = 0.0,
         runtime_ms_per_step = 0.0;
};
SweepRow summarise_sweep(const std::string& domain, double reliability, int simulations, const std::vector<CaseResult>& results);
std::string sweep_table(const std::vector<SweepRow>& rows);

}  // namespace d4gr::eval
