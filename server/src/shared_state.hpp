// What every connection shares (Beast's shared_state): the router, the limits,
// and the registry of open WebSocket connections that shutdown closes with 1001.
#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "config.hpp"
#include "live_session.hpp"
#include "logger.hpp"
#include "metrics.hpp"
#include "rest_api.hpp"

namespace d4gr::server {

class shared_state {
 public:
  shared_state(rest_api& api, const Config& config, metrics& stats, logger& log)
      : api(api), config(config), stats(stats), log(log) {}

  rest_api& api;
  const Config& config;
  metrics& stats;
  logger& log;
  std::atomic<bool> stopping{false};              // no new requests; close after the current one
  std::atomic<std::int64_t> active_requests{0};   // read and not yet written back
  std::atomic<std::int64_t> connections{0};
  // Connections over the bound that are still answered 503 (beyond: closed at once).
  const std::size_t refusal_margin = 64;

  // The open WebSocket connections (as watchers: shutdown only closes them).
  void join(const watcher* ws, std::weak_ptr<watcher> p);
  void leave(const watcher* ws);
  std::vector<std::shared_ptr<watcher>> websockets() const;
  std::size_t websocket_count() const;

 private:
  mutable std::mutex mutex_;
  std::map<const watcher*, std::weak_ptr<watcher>> websockets_;
};

}  // namespace d4gr::server
