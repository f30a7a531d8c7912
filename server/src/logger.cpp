#include "logger.hpp"

#include <chrono>
#include <ctime>

namespace d4gr::server {

namespace {

std::string now_iso() {
  using namespace std::chrono;
  const auto now = system_clock::now();
  const auto ms = duration_cast<milliseconds>(now.time_since_epoch()).count() % 1000;
  const std::time_t t = system_clock::to_time_t(now);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[96];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday,
                tm.tm_hour, tm.tm_min, tm.tm_sec, static_cast<int>(ms));
  return buf;
}

const char* name_of(log_level l) {
  switch (l) {
    case log_level::debug: return "debug";
    case log_level::info: return "info";
    case log_level::warn: return "warn";
    case log_level::error: return "error";
  }
  return "info";
}

}  // namespace

log_level logger::level_from_string(std::string_view s) {
  if (s == "debug") return log_level::debug;
  if (s == "warn") return log_level::warn;
  if (s == "error") return log_level::error;
  return log_level::info;
}

void logger::log(log_level l, std::string_view msg, nlohmann::json fields) {
  if (!enabled(l)) return;
  std::uint64_t suppressed = 0;
  if (l >= log_level::warn) {
    std::lock_guard lock(mutex_);
    auto& w = windows_[std::string(msg)];
    const auto now = std::chrono::steady_clock::now();
    if (now - w.start >= std::chrono::seconds(1)) {
      w.start = now;
      w.lines = 0;
    }
    if (++w.lines > burst) {
      ++w.suppressed;
      return;
    }
    suppressed = w.suppressed;
    w.suppressed = 0;
  }
  nlohmann::json line;
  line["ts"] = now_iso();
  line["level"] = name_of(l);
  line["msg"] = msg;
  if (fields.is_object())
    for (auto it = fields.begin(); it != fields.end(); ++it) line[it.key()] = std::move(it.value());
  if (suppressed > 0) line["suppressed"] = suppressed;
  const std::string text = line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
  std::lock_guard lock(mutex_);
  std::fwrite(text.data(), 1, text.size(), out_);
  std::fflush(out_);
}

}  // namespace d4gr::server
