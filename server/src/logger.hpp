// Structured logs: one JSON object per line on stderr,
//   {"ts":"2024-05-01T10:00:00.123Z","level":"info","msg":"listening","port":8080}
// Passed to every service (no global logger). Callers never pass a token, a
// query string or a request body: only ids, routes, statuses and counts.
//
// Warnings and errors are rate-limited per message: at most `burst` lines of
// one message per second; the next line that gets through carries
// "suppressed": N. A fault that repeats (a full disk, a flood of bad
// connections) then costs a few lines a second, not a disk of log.
#pragma once

#include <cstdio>
#include <mutex>
#include <string>
#include <string_view>
#include <chrono>
#include <unordered_map>

#include <nlohmann/json.hpp>

namespace d4gr::server {

enum class log_level { debug = 0, info = 1, warn = 2, error = 3 };

class logger {
 public:
  explicit logger(log_level min = log_level::info, std::FILE* out = stderr) : min_(min), out_(out) {}
  static log_level level_from_string(std::string_view s);

  bool enabled(log_level l) const { return l >= min_; }
  void log(log_level l, std::string_view msg, nlohmann::json fields = nlohmann::json::object());
  void debug(std::string_view m, nlohmann::json f = nlohmann::json::object()) { log(log_level::debug, m, std::move(f)); }
  void info(std::string_view m, nlohmann::json f = nlohmann::json::object()) { log(log_level::info, m, std::move(f)); }
  void warn(std::string_view m, nlohmann::json f = nlohmann::json::object()) { log(log_level::warn, m, std::move(f)); }
  void error(std::string_view m, nlohmann::json f = nlohmann::json::object()) { log(log_level::error, m, std::move(f)); }

 private:
  struct window {
    std::chrono::steady_clock::time_point start;
    int lines = 0;
    std::uint64_t suppressed = 0;
  };
  static constexpr int burst = 5;

  log_level min_;
  std::FILE* out_;
  std::mutex mutex_;  // one line at a time
  std::unordered_map<std::string, window> windows_;  // by message (a literal in the code)
};

}  // namespace d4gr::server
