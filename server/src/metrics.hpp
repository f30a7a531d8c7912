// Prometheus metrics, rendered as text at GET /metrics:
//   d4gr_http_requests_total{route,method,status}   counter
//   d4gr_step_duration_seconds{input}                histogram: input received -> reply (durable)
//   d4gr_engine_duration_seconds{input}              histogram: the engine call alone
//   d4gr_sessions_open                               gauge
//   d4gr_websocket_connections                       gauge
//   d4gr_websocket_messages_total{direction}         counter
//   d4gr_websocket_closed_slow_total                 counter (slow readers dropped)
//   d4gr_rate_limited_total                          counter
//   d4gr_sqlite_commit_seconds                       histogram (group commits, from the store)
//   d4gr_sqlite_queue_depth, d4gr_sqlite_*_total     from the store's writer stats
//   d4gr_store_writable, d4gr_store_unwritable_transitions_total   the store's health (disk full, read-only)
//   d4gr_phase{phase}                                gauge: 1 for the lifecycle phase we are in
//   d4gr_replica_lease_fresh                         gauge: 1 while this replica may write
//   d4gr_sessions_claimed_total, d4gr_sessions_relinquished_total, d4gr_redirects_total  ownership
// Label values are route templates and fixed words only; render escapes them
// anyway, so no client string can ever shape a line.
// Safe from any thread: counters and histograms are atomics; the labelled
// request counter copies out under its lock.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <tuple>

#include "d4gr/storage/writer.hpp"
#include "lifecycle.hpp"

namespace d4gr::server {

class histogram {
 public:
  static constexpr std::array<double, 14> bounds{0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05,
                                                 0.1,    0.25,  0.5,    1.0,   2.5,   5.0,  10.0};
  void observe(double seconds) noexcept;
  void render(std::string& out, const std::string& name, const std::string& labels) const;

 private:
  std::array<std::atomic<std::uint64_t>, bounds.size() + 1> buckets_{};  // non-cumulative
  std::atomic<std::uint64_t> count_{0};
  std::atomic<std::uint64_t> sum_us_{0};
};

class metrics {
 public:
  void count_request(const std::string& route, const std::string& method, int status);
  histogram& step_duration(bool speech) { return speech ? step_speech_ : step_sensor_; }
  histogram& engine_duration(bool speech) { return speech ? engine_speech_ : engine_sensor_; }

  std::atomic<std::int64_t> sessions_open{0};
  std::atomic<std::int64_t> websocket_connections{0};
  std::atomic<std::uint64_t> ws_messages_in{0};
  std::atomic<std::uint64_t> ws_messages_out{0};
  std::atomic<std::uint64_t> ws_closed_slow{0};
  std::atomic<std::uint64_t> rate_limited{0};
  std::atomic<std::int64_t> http_connections{0};
  std::atomic<std::uint64_t> sessions_claimed{0};       // claimed or taken over from another replica
  std::atomic<std::uint64_t> sessions_relinquished{0};  // lost to a takeover
  std::atomic<std::uint64_t> redirects{0};              // 307 to the owning replica
  std::function<server::phase()> current_phase;         // set once by the composition root
  std::function<bool()> lease_fresh;

  std::string render(const storage::WriterStats& store, const storage::StoreHealth& health) const;

 private:
  mutable std::mutex mutex_;
  std::map<std::tuple<std::string, std::string, int>, std::uint64_t> requests_;
  histogram step_sensor_, step_speech_, engine_sensor_, engine_speech_;
};

}  // namespace d4gr::server
