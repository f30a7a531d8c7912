#include "shared_state.hpp"

namespace d4gr::server {

void shared_state::join(const watcher* ws, std::weak_ptr<watcher> p) {
  std::lock_guard lock(mutex_);
  websockets_[ws] = std::move(p);
}

void shared_state::leave(const watcher* ws) {
  std::lock_guard lock(mutex_);
  websockets_.erase(ws);
}

std::vector<std::shared_ptr<watcher>> shared_state::websockets() const {
  std::lock_guard lock(mutex_);
  std::vector<std::shared_ptr<watcher>> out;
  for (const auto& [k, w] : websockets_)
    if (auto p = w.lock()) out.push_back(std::move(p));
  return out;
}

std::size_t shared_state::websocket_count() const {
  std::lock_guard lock(mutex_);
  return websockets_.size();
}

}  // namespace d4gr::server
