// The server's one lifecycle phase, owned by the composition root (server.cpp):
//
//   starting   store, domains, listener and replica registration are being set up
//   restoring  the sessions this replica owns are replayed from the log
//   serving    requests are answered (/readyz 200)
//   draining   a signal came: no new connections or inputs; accepted steps finish,
//              WebSockets get 1001, the replica's sessions are released
//   stopped    every service has stopped; the process exits
//
// Phases only move forward. Readers (the router, /readyz, /metrics) see the phase
// through an atomic; every change is logged with the time spent in the previous one.
#pragma once

#include <atomic>
#include <chrono>
#include <string_view>

#include "logger.hpp"

namespace d4gr::server {

enum class phase : int { starting = 0, restoring, serving, draining, stopped };
inline constexpr phase all_phases[] = {phase::starting, phase::restoring, phase::serving, phase::draining,
                                       phase::stopped};

constexpr std::string_view to_string(phase p) noexcept {
  switch (p) {
    case phase::starting: return "starting";
    case phase::restoring: return "restoring";
    case phase::serving: return "serving";
    case phase::draining: return "draining";
    case phase::stopped: return "stopped";
  }
  return "starting";
}

class lifecycle {
 public:
  explicit lifecycle(logger& log) : log_(log) {}

  phase now() const noexcept { return phase_.load(); }
  bool serving() const noexcept { return now() == phase::serving; }
  // The sessions are restored: serving, or draining what was accepted.
  bool restored() const noexcept { return static_cast<int>(now()) >= static_cast<int>(phase::serving); }

  // Moves to `next` (never back) and logs it.
  void enter(phase next) {
    const phase before = phase_.load();
    if (static_cast<int>(next) <= static_cast<int>(before)) return;
    const auto now_t = std::chrono::steady_clock::now();
    const double ms = std::chrono::duration<double, std::milli>(now_t - since_).count();
    since_ = now_t;
    phase_ = next;
    log_.info("phase", {{"phase", to_string(next)}, {"from", to_string(before)}, {"ms_in_previous", ms}});
  }

 private:
  logger& log_;
  std::atomic<phase> phase_{phase::starting};
  std::chrono::steady_clock::time_point since_ = std::chrono::steady_clock::now();
};

}  // namespace d4gr::server
