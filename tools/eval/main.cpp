// d4gr-eval: the paper's experiments in the seeded simulator.
//
//   d4gr-eval --domain kitchen|blocks[,..] --policy htn[,greedy,random_ask,d4gr,always_ask,ask_when_needed]
//             --reliability 0.8,0.9,0.95,0.99 --trials N --seed S [--case K]
//             [--format table|csv|json] [--out DIR] [--plot DIR]
//             [--simulations N] [--sweep-simulations 0,10,30,100]
//             [--ask-rate P|d4gr] [--exploration C] [--question-cost Q]
//             [--preset default|paper|wang2017] [--noise random|scripted|none]
//             [--scenario FILE] [--trace FILE]
//
// --ask-rate: random_ask's share of steps with a question; "d4gr" (the
// default) uses D4GR's question frequency in the same domain and reliability
// over the cases run (then d4gr must be among the policies), rounded to 6
// decimals so that the CSV's ask_rate column reproduces the run.
//
// The same seed gives byte-identical output except for the runtime columns.
// Exit codes: 0 ok, 2 bad arguments (unknown domain, case or policy, a
// reliability outside (0.5, 1], a count that is not a non-negative integer, a
// malformed domain or scenario file).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "d4gr/api/domain_json.hpp"
#include "d4gr/evaluation.hpp"
#include "report.hpp"
#include "trace.hpp"

#ifndef D4GR_DEFAULT_DOMAINS
#define D4GR_DEFAULT_DOMAINS "domains"
#endif

namespace {

using namespace d4gr;
namespace fs = std::filesystem;

constexpr const char* usage_text =
    "usage: d4gr-eval --domain kitchen|blocks --policy htn,greedy,random_ask,d4gr,always_ask,ask_when_needed\n"
    "                 --reliability 0.8,0.9,0.95,0.99 --trials N --seed S [--case K]\n"
    "                 [--format table|csv|json] [--out DIR] [--plot DIR] [--domains DIR]\n"
    "                 [--simulations N] [--sweep-simulations 0,10,30,100] [--ask-rate P|d4gr]\n"
    "                 [--exploration C] [--question-cost Q] [--lookahead N] [--lookahead-margin M]\n"
    "                 [--preset default|paper|wang2017] [--noise random|scripted|none]\n"
    "                 [--scenario FILE] [--trace FILE]\n"
    "  --preset    recognition settings (default: default; paper reproduces the research code)\n"
    "  --noise     random: each effect reported with probability r (default); scripted: every\n"
    "              effect except the scenario's `missed` sensors; none: every effect\n"
    "  --scenario  run this scenario file instead of the domain's scenarios (one domain)\n"
    "  --trace     write one JSON line per (trial, step) to FILE\n"
    "  --simulations  0 (default): the one-step decision with a paired lookahead; N > 0: POUCT\n"
    "  --ask-rate  random_ask's question rate; d4gr (default): D4GR's own rate in the same run\n";

[[noreturn]] void usage_error(const std::string& message) {
  std::cerr << "d4gr-eval: " << message << "\n" << usage_text;
  std::exit(2);
}

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

double parse_number(const std::string& s, const std::string& flag) {
  try {
    std::size_t used = 0;
    const double v = std::stod(s, &used);
    if (used != s.size()) throw std::invalid_argument(s);
    return v;
  } catch (const std::exception&) {
    usage_error(flag + " expects a number, got \"" + s + "\"");
  }
}

// A whole number in [low, high] (counts, case numbers): "1e10", "-3", "2.5" are errors.
int parse_count(const std::string& s, const std::string& flag, int low, int high) {
  const double v = parse_number(s, flag);
  if (!std::isfinite(v) || v != std::floor(v) || v < low || v > high)
    usage_error(flag + " must be an integer from " + std::to_string(low) + " to " + std::to_string(high) + ", not " + s);
  return static_cast<int>(v);
}

// A finite number >= 0 (costs, constants): "-3", "nan", "inf" are errors.
double parse_nonnegative(const std::string& s, const std::string& flag) {
  const double v = parse_number(s, flag);
  if (!std::isfinite(v) || v < 0) usage_error(flag + " must be a finite number >= 0, not " + s);
  return v;
}

struct Options {
  std::vector<std::string> domains{"kitchen"};
  std::vector<PolicyKind> policies{PolicyKind::htn};
  std::vector<double> reliabilities{0.8, 0.9, 0.95, 0.99};
  int trials = 20;
  std::uint64_t seed = 1;
  std::optional<int> case_number;
  std::string format = "table";
  std::optional<fs::path> out_dir, plot_dir;
  fs::path domain_dir = D4GR_DEFAULT_DOMAINS;
  std::optional<int> simulations;
  std::optional<double> exploration;
  std::optional<double> question_cost;
  std::optional<int> lookahead;
  std::optional<double> lookahead_margin;
  std::vector<int> sweep;
  std::string preset = "default";
  NoiseMode noise = NoiseMode::random;
  std::optional<fs::path> scenario_file, trace_file;
  std::optional<double> ask_rate;  // none: D4GR's own rate
};

Options parse(int argc, char** argv) {
  Options o;
  if (const char* env = std::getenv("D4GR_DOMAINS")) o.domain_dir = env;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) usage_error(flag + " needs a value");
      return argv[++i];
    };
    if (flag == "--domain") o.domains = split(value());
    else if (flag == "--policy") {
      o.policies.clear();
      for (const auto& p : split(value())) {
        const auto kind = policy_from_string(p);
        if (!kind)
          usage_error("unknown policy \"" + p + "\" (known: d4gr, htn, always_ask, greedy, random_ask, ask_when_needed)");
        o.policies.push_back(*kind);
      }
    } else if (flag == "--reliability") {
      o.reliabilities.clear();
      for (const auto& r : split(value())) {
        const double v = parse_number(r, flag);
        if (!(v > 0.5 && v <= 1.0)) usage_error("reliability " + r + " is outside (0.5, 1]");
        o.reliabilities.push_back(v);
      }
    } else if (flag == "--trials") {
      o.trials = parse_count(value(), flag, 1, 1000000);
    } else if (flag == "--seed") {
      const std::string s = value();
      try {
        std::size_t used = 0;
        // stoull accepts "-1" (and wraps it): only digits are a seed.
        if (s.empty() || s.find_first_not_of("0123456789") != std::string::npos) throw std::invalid_argument(s);
        o.seed = std::stoull(s, &used);
        if (used != s.size()) throw std::invalid_argument(s);
      } catch (const std::exception&) {
        usage_error("--seed expects a non-negative integer");
      }
    } else if (flag == "--case") {
      o.case_number = parse_count(value(), flag, 1, 1000000);
    } else if (flag == "--format") {
      o.format = value();
      if (o.format != "table" && o.format != "csv" && o.format != "json") usage_error("unknown format \"" + o.format + "\"");
    } else if (flag == "--out") o.out_dir = value();
    else if (flag == "--plot") o.plot_dir = value();
    else if (flag == "--domains") o.domain_dir = value();
    // 0 simulations: the default one-step decision; > 0: POUCT with that budget.
    else if (flag == "--simulations") o.simulations = parse_count(value(), flag, 0, 1000000);
    else if (flag == "--exploration") o.exploration = parse_nonnegative(value(), flag);
    else if (flag == "--question-cost") o.question_cost = parse_nonnegative(value(), flag);
    else if (flag == "--lookahead") o.lookahead = parse_count(value(), flag, 0, 1000000);
    else if (flag == "--lookahead-margin") o.lookahead_margin = parse_nonnegative(value(), flag);
    else if (flag == "--sweep-simulations") {
      for (const auto& s : split(value())) o.sweep.push_back(parse_count(s, flag, 0, 1000000));
      if (o.sweep.empty()) usage_error("--sweep-simulations needs at least one count");
    } else if (flag == "--ask-rate") {
      const std::string v = value();
      if (v == "d4gr") o.ask_rate.reset();
      else {
        const double rate = parse_number(v, flag);
        if (!(rate >= 0.0 && rate <= 1.0)) usage_error("--ask-rate " + v + " is outside [0, 1]");
        o.ask_rate = rate;
      }
    } else if (flag == "--preset") {
      o.preset = value();
      if (!RecognitionConfig::preset(o.preset)) usage_error("unknown preset \"" + o.preset + "\" (known: default, paper, wang2017)");
    } else if (flag == "--noise") {
      const std::string n = value();
      const auto mode = noise_mode_from_string(n);
      if (!mode) usage_error("unknown noise \"" + n + "\" (known: random, scripted, none)");
      o.noise = *mode;
    } else if (flag == "--scenario") o.scenario_file = value();
    else if (flag == "--trace") o.trace_file = value();
    else if (flag == "--help" || flag == "-h") {
      std::cout << usage_text;
      std::exit(0);
    } else usage_error("unknown option " + flag);
  }
  if (o.scenario_file && o.domains.size() != 1) usage_error("--scenario needs exactly one --domain");
  if (o.domains.empty() || o.policies.empty() || o.reliabilities.empty()) usage_error("empty list");
  const auto has = [&](PolicyKind p) { return std::find(o.policies.begin(), o.policies.end(), p) != o.policies.end(); };
  if (has(PolicyKind::random_ask) && !o.ask_rate && !has(PolicyKind::d4gr))
    usage_error("random_ask at D4GR's rate needs d4gr among the policies (or give --ask-rate P)");
  return o;
}

struct LoadedDomain {
  std::shared_ptr<const Domain> domain;
  std::vector<Scenario> scenarios;
};

LoadedDomain load(const Options& o, const std::string& name) {
  const fs::path file = o.domain_dir / (name + ".json");
  if (!fs::exists(file)) usage_error("unknown domain \"" + name + "\" (no " + file.string() + ")");
  auto loaded = api::load_domain_file(file.string());
  if (auto* err = std::get_if<api::LoadError>(&loaded)) {
    std::cerr << "d4gr-eval: " << file.string() << ": " << err->summary() << "\n";
    std::exit(2);
  }
  LoadedDomain out;
  out.domain = std::get<std::shared_ptr<const Domain>>(loaded);
  if (o.scenario_file) {
    auto sc = api::load_scenario_file(o.scenario_file->string(), *out.domain);
    if (auto* err = std::get_if<api::LoadError>(&sc)) {
      std::cerr << "d4gr-eval: " << o.scenario_file->string() << ": " << err->summary() << "\n";
      std::exit(2);
    }
    out.scenarios.push_back(std::get<Scenario>(std::move(sc)));
  } else {
    try {
      out.scenarios = api::load_scenario_dir((o.domain_dir / "scenarios" / name).string(), *out.domain);
    } catch (const std::exception& e) {
      std::cerr << "d4gr-eval: " << e.what() << "\n";
      std::exit(2);
    }
  }
  if (o.case_number) {
    std::vector<Scenario> one;
    for (auto& s : out.scenarios)
      if (s.case_number == *o.case_number) one.push_back(s);
    if (one.empty()) usage_error("domain " + name + " has no case " + std::to_string(*o.case_number));
    out.scenarios = std::move(one);
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  const Options o = parse(argc, argv);
  std::vector<LoadedDomain> domains;
  for (const auto& name : o.domains) domains.push_back(load(o, name));

  const auto origin = std::chrono::steady_clock::now();
  const Clock clock = [origin] {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - origin).count();
  };

  EvalSettings settings;
  settings.trials = o.trials;
  settings.seed = o.seed;
  if (o.simulations) settings.session.planner.simulations = *o.simulations;
  settings.session.recognition = *RecognitionConfig::preset(o.preset);
  settings.noise = o.noise;
  if (o.exploration) settings.session.planner.exploration = *o.exploration;
  if (o.question_cost) settings.session.planner.question_cost = *o.question_cost;
  if (o.lookahead) settings.session.planner.lookahead_samples = *o.lookahead;
  if (o.lookahead_margin) settings.session.planner.lookahead_margin = *o.lookahead_margin;
  std::ofstream trace;
  if (o.trace_file) {
    trace.open(*o.trace_file);
    if (!trace) {
      std::cerr << "d4gr-eval: cannot write " << o.trace_file->string() << "\n";
      return 2;
    }
  }
  auto run = [&](const LoadedDomain& d, const Scenario& sc, PolicyKind policy, double r, EvalSettings s) {
    if (trace.is_open()) {
      const eval::TraceContext context{d.domain.get(), sc.case_number, policy, r};
      s.on_step = [&trace, context](const TraceStep& step) { trace << eval::trace_line(context, step) << "\n"; };
    }
    return evaluate_case(d.domain, sc, policy, r, s, clock);
  };

  if (!o.sweep.empty()) {
    std::vector<eval::SweepRow> rows;
    for (const auto& d : domains)
      for (double r : o.reliabilities)
        for (int sims : o.sweep) {
          EvalSettings s = settings;
          s.session.planner.simulations = sims;
          // 0: the shipped decision; > 0: POUCT alone (no lookahead), to compare.
          if (sims > 0) s.session.planner.lookahead_samples = 0;
          std::vector<CaseResult> results;
          for (const auto& sc : d.scenarios) results.push_back(run(d, sc, PolicyKind::d4gr, r, s));
          rows.push_back(eval::summarise_sweep(d.domain->name, r, sims, results));
        }
    std::cout << eval::sweep_table(rows);
    return 0;
  }

  std::vector<CaseResult> results;
  for (const auto& d : domains) {
    std::vector<CaseResult> mine;
    // random_ask last: at D4GR's rate it needs D4GR's results first.
    for (bool control : {false, true})
      for (auto policy : o.policies) {
        if ((policy == PolicyKind::random_ask) != control) continue;
        for (double r : o.reliabilities) {
          EvalSettings s = settings;
          if (control) {
            double rate = 0.0;
            if (o.ask_rate) rate = *o.ask_rate;
            else {
              double sum = 0.0;
              int n = 0;
              for (const auto& c : mine)
                if (c.policy == PolicyKind::d4gr && c.reliability == r) sum += c.question_frequency, ++n;
              rate = n > 0 ? std::round(sum / n * 1e6) / 1e6 : 0.0;
            }
            s.session.ask_rate = rate;
          }
          for (const auto& sc : d.scenarios) mine.push_back(run(d, sc, policy, r, s));
        }
      }
    // Back to the order of --policy.
    std::stable_sort(mine.begin(), mine.end(), [&](const CaseResult& a, const CaseResult& b) {
      return std::find(o.policies.begin(), o.policies.end(), a.policy) < std::find(o.policies.begin(), o.policies.end(), b.policy);
    });
    results.insert(results.end(), mine.begin(), mine.end());
  }

  const eval::RunInfo info{o.seed, o.trials, settings.session.planner.simulations, settings.session.planner.max_depth,
                           settings.session.planner.lookahead_samples};
  std::string text;
  if (o.format == "json") text = eval::to_json(results, info);
  else if (o.format == "csv") text = eval::to_csv(results);
  else text = eval::to_tables(results, info);
  std::cout << text;

  if (o.out_dir) {
    fs::create_directories(*o.out_dir);
    std::ofstream(*o.out_dir / "results.json") << eval::to_json(results, info);
    std::ofstream(*o.out_dir / "results.csv") << eval::to_csv(results);
    std::ofstream(*o.out_dir / "tables.md") << eval::to_tables(results, info);
  }
  if (o.plot_dir) {
    const auto problem = eval::plot(results, *o.plot_dir, o.seed);
    if (!problem.empty()) {
      std::cerr << "d4gr-eval: plot: " << problem << "\n";
      return 1;
    }
  }
  return 0;
}
