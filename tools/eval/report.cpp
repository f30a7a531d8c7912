#include "report.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "d4gr/rng.hpp"

namespace d4gr::eval {

namespace {

std::string fixed(double v, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

std::string r_label(double r) {
  std::string s = fixed(r, 3);
  while (s.size() > 3 && s.back() == '0') s.pop_back();
  return s;
}

const char* category_title(Category c) {
  switch (c) {
    case Category::single_goal_correct_steps: return "Single goal, correct steps";
    case Category::multiple_goals_correct_steps: return "Multiple goals, correct steps";
    case Category::single_goal_wrong_steps: return "Single goal, wrong steps";
    case Category::multiple_goals_wrong_steps: return "Multiple goals, wrong steps";
  }
  return "";
}

const char* policy_title(PolicyKind p) {
  switch (p) {
    case PolicyKind::d4gr: return "D4GR";
    case PolicyKind::htn: return "HTN";
    case PolicyKind::always_ask: return "ALWAYS-ASK";
    case PolicyKind::greedy: return "GREEDY";
    case PolicyKind::random_ask: return "random_ask";
    case PolicyKind::ask_when_needed: return "ask_when_needed";
  }
  return "";
}

template <class T>
std::vector<T> ordered_unique(const std::vector<CaseResult>& results, T (*key)(const CaseResult&)) {
  std::vector<T> out;
  for (const auto& r : results)
    if (std::find(out.begin(), out.end(), key(r)) == out.end()) out.push_back(key(r));
  return out;
}
std::string domain_of(const CaseResult& r) { return r.domain; }
PolicyKind policy_of(const CaseResult& r) { return r.policy; }
double reliability_of(const CaseResult& r) { return r.reliability; }
Category category_of(const CaseResult& r) { return r.category; }

struct Mean {
  double sum = 0.0;
  int n = 0;
  void add(double v) { sum += v, ++n; }
  double value() const { return n > 0 ? sum / n : 0.0; }
};

// Mean of `metric` over the results matching the filter.
template <class Filter, class Metric>
Mean mean_of(const std::vector<CaseResult>& results, Filter filter, Metric metric) {
  Mean m;
  for (const auto& r : results)
    if (filter(r)) m.add(metric(r));
  return m;
}

// A ratio of sums over trials (case x trial cells) with a 95 % percentile
// bootstrap interval: the cells are resampled with replacement, 1000 times,
// from a stream seeded by the run's seed and the aggregate's name, so the
// same run prints the same intervals. Every case has the same number of
// trials and scored steps per trial, so the ratio of sums equals the paper's
// mean over cases.
struct Estimate {
  bool defined = false;
  double value = 0.0, low = 0.0, high = 0.0;
};

struct Cells {
  std::vector<double> num, den;
  void add(double n, double d) { num.push_back(n), den.push_back(d); }
};

std::uint64_t label_hash(const std::string& s) {
  std::uint64_t h = 1469598103934665603ULL;  // FNV-1a
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ULL;
  return h;
}

Estimate bootstrap(const Cells& cells, std::uint64_t seed, const std::string& label) {
  Estimate e;
  double n = 0.0, d = 0.0;
  for (std::size_t i = 0; i < cells.num.size(); ++i) n += cells.num[i], d += cells.den[i];
  if (!(d > 0.0)) return e;
  e.defined = true;
  e.value = n / d;
  Rng rng(seed ^ label_hash(label));
  std::vector<double> reps;
  const std::size_t k = cells.num.size();
  for (int b = 0; b < 1000; ++b) {
    double bn = 0.0, bd = 0.0;
    for (std::size_t i = 0; i < k; ++i) {
      const std::size_t j = rng.below(k);
      bn += cells.num[j], bd += cells.den[j];
    }
    if (bd > 0.0) reps.push_back(bn / bd);
  }
  if (reps.empty()) {
    e.low = e.high = e.value;
    return e;
  }
  std::sort(reps.begin(), reps.end());
  auto at = [&](double q) { return reps[std::min(reps.size() - 1, static_cast<std::size_t>(q * static_cast<double>(reps.size())))]; };
  e.low = at(0.025), e.high = at(0.975);
  return e;
}

std::string show(const Estimate& e, int digits) {
  if (!e.defined) return "-";
  return fixed(e.value, digits) + " [" + fixed(e.low, digits) + ", " + fixed(e.high, digits) + "]";
}

enum class Metric { goal, plan, questions, reward, precision, recall, needs_help };

// The cells of `metric` over the results matching the filter.
template <class Filter>
Cells cells_of(const std::vector<CaseResult>& results, Filter filter, Metric metric) {
  Cells c;
  for (const auto& r : results) {
    if (!filter(r)) continue;
    for (const auto& t : r.trial_results) switch (metric) {
        case Metric::goal:  // a case without scored steps counts as correct (as in its case figure)
          t.goal_scored > 0 ? c.add(static_cast<double>(t.goal_correct) / t.goal_scored, 1.0) : c.add(1.0, 1.0);
          break;
        case Metric::plan:
          t.plan_scored > 0 ? c.add(static_cast<double>(t.plan_correct) / t.plan_scored, 1.0) : c.add(1.0, 1.0);
          break;
        case Metric::questions: c.add(t.steps > 0 ? static_cast<double>(t.questions) / t.steps : 0.0, 1.0); break;
        case Metric::reward: c.add(t.reward, 1.0); break;
        case Metric::precision: c.add(t.questions_needed, t.questions); break;
        case Metric::recall: c.add(t.questions_needed, t.needs_help_steps); break;
        case Metric::needs_help: c.add(t.needs_help_steps, 1.0); break;
      }
  }
  return c;
}

void accuracy_table(std::ostringstream& out, const std::vector<CaseResult>& results, const std::string& domain,
                    const char* title, Metric metric, std::uint64_t seed) {
  const auto policies = ordered_unique(results, policy_of);
  const auto rs = ordered_unique(results, reliability_of);
  std::vector<Category> categories;
  for (auto c : {Category::single_goal_correct_steps, Category::multiple_goals_correct_steps,
                 Category::single_goal_wrong_steps, Category::multiple_goals_wrong_steps})
    if (std::any_of(results.begin(), results.end(), [&](const CaseResult& r) { return r.domain == domain && r.category == c; }))
      categories.push_back(c);
  out << "\n### " << domain << ": " << title << "\n\n| category | method |";
  for (double r : rs) out << " r=" << r_label(r) << " |";
  out << "\n|---|---|";
  for (std::size_t i = 0; i < rs.size(); ++i) out << "---:|";
  out << "\n";
  auto row = [&](const std::string& label, PolicyKind p, auto category_filter) {
    out << "| " << label << " | " << policy_title(p) << " |";
    for (double r : rs) {
      const Cells cells = cells_of(
          results,
          [&](const CaseResult& c) { return c.domain == domain && c.policy == p && c.reliability == r && category_filter(c); },
          metric);
      out << " " << show(bootstrap(cells, seed, domain + title + label + policy_title(p) + r_label(r)), 3) << " |";
    }
    out << "\n";
  };
  for (auto c : categories)
    for (auto p : policies) row(category_title(c), p, [c](const CaseResult& x) { return x.category == c; });
  for (auto p : policies) row("**All cases**", p, [](const CaseResult&) { return true; });
}

}  // namespace

std::string to_tables(const std::vector<CaseResult>& results, const RunInfo& info) {
  std::ostringstream out;
  out << "# d4gr-eval results\n\nseed " << info.seed << ", " << info.trials
      << " trials per case and reliability; D4GR planner: "
      << (info.lookahead_samples > 0
              ? "the exact one-step decision on the belief's expected reward, with a paired lookahead (" +
                    std::to_string(info.lookahead_samples) + " sampled states) at close calls"
          : info.simulations > 0 ? std::to_string(info.simulations) + " POUCT simulations, depth " + std::to_string(info.max_depth)
                                 : std::string("the exact one-step decision on the belief's expected reward"))
      << ". Accuracies are means over the category's cases (paper notebook convention); brackets: 95 % bootstrap\n"
         "intervals over case x trial (1000 resamples, seeded). A step *needs help* when the scenario labels it a\n"
         "mistake or a sensor missed one of its effects; the return (+5 / -5 / -5 / -10) is scored against that truth\n"
         "for every policy. Precision: share of questions asked at steps that needed help; recall: share of those\n"
         "steps with a question.\n";
  const auto domains = ordered_unique(results, domain_of);
  for (const auto& d : domains) {
    accuracy_table(out, results, d, "Top-1 goal accuracy", Metric::goal, info.seed);
    accuracy_table(out, results, d, "plan (next-step) accuracy", Metric::plan, info.seed);
  }
  // Table II, one row per method and reliability: the paper's runtime, return
  // and question frequency, plus the questions' precision and recall.
  const auto policies = ordered_unique(results, policy_of);
  const auto rs = ordered_unique(results, reliability_of);
  for (const auto& d : domains) {
    out << "\n### " << d
        << ": Table II (runtime, cumulative return, questions) and the questions against the truth\n\n"
           "| r | method | goal accuracy | plan accuracy | return | questions/step | precision | recall | needs help/trial | runtime ms/step |\n"
           "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n";
    for (double r : rs)
      for (auto p : policies) {
        auto filter = [&](const CaseResult& c) { return c.domain == d && c.policy == p && c.reliability == r; };
        if (std::none_of(results.begin(), results.end(), filter)) continue;
        const std::string key = d + policy_title(p) + r_label(r);
        const Mean t = mean_of(results, filter, [](const CaseResult& c) { return c.runtime_ms_per_step; });
        out << "| " << r_label(r) << " | " << policy_title(p) << " | "
            << show(bootstrap(cells_of(results, filter, Metric::goal), info.seed, key + "goal"), 3) << " | "
            << show(bootstrap(cells_of(results, filter, Metric::plan), info.seed, key + "plan"), 3) << " | "
            << show(bootstrap(cells_of(results, filter, Metric::reward), info.seed, key + "reward"), 2) << " | "
            << show(bootstrap(cells_of(results, filter, Metric::questions), info.seed, key + "questions"), 3) << " | "
            << show(bootstrap(cells_of(results, filter, Metric::precision), info.seed, key + "precision"), 2) << " | "
            << show(bootstrap(cells_of(results, filter, Metric::recall), info.seed, key + "recall"), 2) << " | "
            << fixed(bootstrap(cells_of(results, filter, Metric::needs_help), info.seed, key + "needs").value, 2) << " | "
            << fixed(t.value(), 3) << " |\n";
      }
  }
  return out.str();
}

std::string to_csv(const std::vector<CaseResult>& results) {
  std::ostringstream out;
  out << "domain,policy,reliability,category,case,trials,steps,goal_accuracy,plan_accuracy,question_frequency,"
         "cumulative_reward,runtime_ms_per_step,needs_help_steps,question_precision,question_recall,ask_rate\n";
  for (const auto& r : results)
    out << r.domain << ',' << to_string(r.policy) << ',' << r_label(r.reliability) << ',' << to_string(r.category) << ','
        << r.case_number << ',' << r.trials << ',' << r.steps << ',' << fixed(r.goal_accuracy, 6) << ','
        << fixed(r.plan_accuracy, 6) << ',' << fixed(r.question_frequency, 6) << ',' << fixed(r.cumulative_reward, 6) << ','
        << fixed(r.runtime_ms_per_step, 4) << ',' << fixed(r.needs_help_steps, 6) << ','
        << (r.question_precision ? fixed(*r.question_precision, 6) : "") << ','
        << (r.question_recall ? fixed(*r.question_recall, 6) : "") << ',' << (r.ask_rate ? fixed(*r.ask_rate, 6) : "") << '\n';
  return out.str();
}

std::string to_json(const std::vector<CaseResult>& results, const RunInfo& info) {
  nlohmann::ordered_json doc;
  doc["seed"] = info.seed;
  doc["trials"] = info.trials;
  doc["planner"] = {{"simulations", info.simulations}, {"max_depth", info.max_depth}};
  auto& arr = doc["results"] = nlohmann::ordered_json::array();
  for (const auto& r : results) {
    arr.push_back({{"domain", r.domain},
                   {"policy", to_string(r.policy)},
                   {"reliability", r.reliability},
                   {"category", to_string(r.category)},
                   {"case", r.case_number},
                   {"trials", r.trials},
                   {"steps", r.steps},
                   {"goal_accuracy", r.goal_accuracy},
                   {"plan_accuracy", r.plan_accuracy},
                   {"question_frequency", r.question_frequency},
                   {"cumulative_reward", r.cumulative_reward},
                   {"runtime_ms_per_step", r.runtime_ms_per_step},
                   {"needs_help_steps", r.needs_help_steps},
                   {"question_precision", r.question_precision ? nlohmann::ordered_json(*r.question_precision) : nullptr},
                   {"question_recall", r.question_recall ? nlohmann::ordered_json(*r.question_recall) : nullptr},
                   {"ask_rate", r.ask_rate ? nlohmann::ordered_json(*r.ask_rate) : nullptr}});
  }
  return doc.dump(2) + "\n";
}

std::string plot(const std::vector<CaseResult>& results, const std::filesystem::path& dir, std::uint64_t seed) {
  std::filesystem::create_directories(dir);
  const auto domains = ordered_unique(results, domain_of);
  const auto policies = ordered_unique(results, policy_of);
  const auto rs = ordered_unique(results, reliability_of);
  const auto categories = ordered_unique(results, category_of);
  // One figure per domain and metric: a panel per category, a line per method
  // (the same colour for a method in every panel).
  const char* colours[] = {"#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02"};
  for (const auto& d : domains)
    for (const auto& [metric_name, metric] :
         std::vector<std::pair<std::string, Metric>>{{"goal", Metric::goal}, {"plan", Metric::plan}}) {
      const auto base = dir / (d + "-" + metric_name + "-accuracy");
      std::ofstream data(base.string() + ".dat");
      int block = 0;
      std::ofstream gp(base.string() + ".gp");
      // noenhanced: policy names such as random_ask are printed as they are, not with subscripts.
      gp << "set terminal pngcairo noenhanced size 1200,900 font 'sans,11'\nset output '" << base.string() << ".png'\n"
         << "set multiplot layout 2,2 title '" << d << ": " << metric_name
         << " accuracy vs sensor reliability (means over each category of cases, 95 % intervals)'\n"
         << "set grid\nset yrange [0:1.05]\nset xlabel 'sensor reliability'\nset ylabel '" << metric_name
         << " accuracy'\nset key bottom right\n";
      for (auto c : categories) {
        gp << "set title '" << category_title(c) << "'\nplot ";
        bool first = true;
        for (std::size_t pi = 0; pi < policies.size(); ++pi) {
          const auto p = policies[pi];
          bool any = false;
          for (double r : rs) {
            const Cells cells = cells_of(
                results, [&](const CaseResult& x) { return x.domain == d && x.category == c && x.policy == p && x.reliability == r; },
                metric);
            const Estimate e = bootstrap(cells, seed, d + metric_name + category_title(c) + policy_title(p) + r_label(r));
            if (!e.defined) continue;
            data << r << ' ' << e.value << ' ' << e.low << ' ' << e.high << '\n';
            any = true;
          }
          if (!any) continue;
          data << "\n\n";
          gp << (first ? "" : ", ") << "'" << base.string() << ".dat' index " << block++ << " with yerrorlines lw 2 pt "
             << (pi + 5) << " lc rgb '" << colours[pi % 6] << "' title '" << policy_title(p) << "'";
          first = false;
        }
        gp << "\n";
      }
      gp << "unset multiplot\n";
      data.close();
      gp.close();
      const std::string cmd = "gnuplot '" + base.string() + ".gp'";
      if (std::system(cmd.c_str()) != 0) return "gnuplot failed (is gnuplot installed?) for " + base.string();
      std::filesystem::remove(base.string() + ".gp");
      std::filesystem::remove(base.string() + ".dat");
    }
  return {};
}

SweepRow summarise_sweep(const std::string& domain, double reliability, int simulations, const std::vector<CaseResult>& results) {
  SweepRow row{domain, reliability, simulations};
  Mean g, p, q, rw, t;
  for (const auto& r : results) {
    g.add(r.goal_accuracy), p.add(r.plan_accuracy), q.add(r.question_frequency), rw.add(r.cumulative_reward);
    t.add(r.runtime_ms_per_step);
  }
  row.goal_accuracy = g.value(), row.plan_accuracy = p.value(), row.question_frequency = q.value();
  row.cumulative_reward = rw.value(), row.runtime_ms_per_step = t.value();
  return row;
}

std::string sweep_table(const std::vector<SweepRow>& rows) {
  std::ostringstream out;
  out << "| domain | r | simulations | goal accuracy | plan accuracy | questions/step | return | runtime ms/step |\n"
         "|---|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const auto& r : rows)
    out << "| " << r.domain << " | " << r_label(r.reliability) << " | " << r.simulations << " | " << fixed(r.goal_accuracy, 3)
        << " | " << fixed(r.plan_accuracy, 3) << " | " << fixed(r.question_frequency, 3) << " | " << fixed(r.cumulative_reward, 2)
        << " | " << fixed(r.runtime_ms_per_step, 3) << " |\n";
  return out.str();
}

}  // namespace d4gr::eval
