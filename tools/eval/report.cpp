#include "report.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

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

void accuracy_table(std::ostringstream& out, const std::vector<CaseResult>& results, const std::string& domain,
                    const char* title, double CaseResult::*metric) {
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
      const Mean m = mean_of(
          results,
          [&](const CaseResult& c) { return c.domain == domain && c.policy == p && c.reliability == r && category_filter(c); },
          [&](const CaseResult& c) { return c.*metric; });
      out << " " << (m.n ? fixed(m.value(), 3) : "-") << " |";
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
      << " trials per case and reliability; D4GR planner: " << info.simulations << " simulations, depth " << info.max_depth
      << ". Accuracies are means over the category's cases (paper notebook convention).\n";
  const auto domains = ordered_unique(results, domain_of);
  for (const auto& d : domains) {
    accuracy_table(out, results, d, "Top-1 goal accuracy", &CaseResult::goal_accuracy);
    accuracy_table(out, results, d, "plan (next-step) accuracy", &CaseResult::plan_accuracy);
  }
  // Table II: runtime, cumulative expected return, question frequency.
  const auto policies = ordered_unique(results, policy_of);
  const auto rs = ordered_unique(results, reliability_of);
  out << "\n### Table II: runtime per step (ms), cumulative expected return, question frequency\n\n| domain | method |";
  for (const char* metric : {"runtime ms", "return", "questions"})
    for (double r : rs) out << " " << metric << " r=" << r_label(r) << " |";
  out << "\n|---|---|";
  for (std::size_t i = 0; i < 3 * rs.size(); ++i) out << "---:|";
  out << "\n";
  for (const auto& d : domains)
    for (auto p : policies) {
      out << "| " << d << " | " << policy_title(p) << " |";
      for (double CaseResult::*metric : {&CaseResult::runtime_ms_per_step, &CaseResult::cumulative_reward, &CaseResult::question_frequency})
        for (double r : rs) {
          const Mean m = mean_of(results, [&](const CaseResult& c) { return c.domain == d && c.policy == p && c.reliability == r; },
                                 [&](const CaseResult& c) { return c.*metric; });
          out << " " << (m.n ? fixed(m.value(), 3) : "-") << " |";
        }
      out << "\n";
    }
  return out.str();
}

std::string to_csv(const std::vector<CaseResult>& results) {
  std::ostringstream out;
  out << "domain,policy,reliability,category,case,trials,steps,goal_accuracy,plan_accuracy,question_frequency,"
         "cumulative_reward,runtime_ms_per_step\n";
  for (const auto& r : results)
    out << r.domain << ',' << to_string(r.policy) << ',' << r_label(r.reliability) << ',' << to_string(r.category) << ','
        << r.case_number << ',' << r.trials << ',' << r.steps << ',' << fixed(r.goal_accuracy, 6) << ','
        << fixed(r.plan_accuracy, 6) << ',' << fixed(r.question_frequency, 6) << ',' << fixed(r.cumulative_reward, 6) << ','
        << fixed(r.runtime_ms_per_step, 4) << '\n';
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
                   {"runtime_ms_per_step", r.runtime_ms_per_step}});
  }
  return doc.dump(2) + "\n";
}

std::string plot(const std::vector<CaseResult>& results, const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  const auto domains = ordered_unique(results, domain_of);
  const auto policies = ordered_unique(results, policy_of);
  const auto rs = ordered_unique(results, reliability_of);
  const auto categories = ordered_unique(results, category_of);
  // One figure per domain and metric: a panel per category, a line per method
  // (the same colour for a method in every panel).
  const char* colours[] = {"#1b9e77", "#d95f02", "#7570b3", "#e7298a"};
  for (const auto& d : domains)
    for (const auto& [metric_name, metric] :
         std::vector<std::pair<std::string, double CaseResult::*>>{{"goal", &CaseResult::goal_accuracy}, {"plan", &CaseResult::plan_accuracy}}) {
      const auto base = dir / (d + "-" + metric_name + "-accuracy");
      std::ofstream data(base.string() + ".dat");
      int block = 0;
      std::ofstream gp(base.string() + ".gp");
      gp << "set terminal pngcairo size 1200,900 font 'sans,11'\nset output '" << base.string() << ".png'\n"
         << "set multiplot layout 2,2 title '" << d << ": " << metric_name
         << " accuracy vs sensor reliability (means over each category of cases)'\n"
         << "set grid\nset yrange [0:1.05]\nset xlabel 'sensor reliability'\nset ylabel '" << metric_name
         << " accuracy'\nset key bottom right\n";
      for (auto c : categories) {
        gp << "set title '" << category_title(c) << "'\nplot ";
        bool first = true;
        for (std::size_t pi = 0; pi < policies.size(); ++pi) {
          const auto p = policies[pi];
          bool any = false;
          for (double r : rs) {
            const Mean m = mean_of(results, [&](const CaseResult& x) { return x.domain == d && x.category == c && x.policy == p && x.reliability == r; },
                                   [&](const CaseResult& x) { return x.*metric; });
            if (!m.n) continue;
            data << r << ' ' << m.value() << '\n';
            any = true;
          }
          if (!any) continue;
          data << "\n\n";
          gp << (first ? "" : ", ") << "'" << base.string() << ".dat' index " << block++ << " with linespoints lw 2 pt "
             << (pi + 5) << " lc rgb '" << colours[pi % 4] << "' title '" << policy_title(p) << "'";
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
