// Accepts TCP connections and hands each to an http_session on its own strand.
//
// Descriptor exhaustion is a state, not a loop: when accept fails with EMFILE
// or ENFILE the listener waits (50 ms, doubling to 1 s) before it accepts
// again, and says so once per episode, instead of re-arming at once and
// spinning a core on a queue of connections it cannot take. Over the
// configured connection bound a connection is answered 503 with Retry-After
// and closed; beyond a small margin over the bound it is closed at once.
#pragma once

#include <chrono>
#include <memory>
#include <string>

#include "net.hpp"
#include "shared_state.hpp"

namespace d4gr::server {

class listener : public std::enable_shared_from_this<listener> {
 public:
  listener(net::io_context& ioc, std::shared_ptr<shared_state> state);

  // Binds and listens; the error message on failure.
  std::string open(const std::string& address, unsigned short port);
  unsigned short port() const { return port_; }
  void run();
  void stop();  // thread-safe; stops accepting

 private:
  void do_accept();
  void on_accept(error_code ec, tcp::socket socket);
  void back_off();

  net::io_context& ioc_;
  tcp::acceptor acceptor_;
  net::steady_timer retry_timer_;
  std::shared_ptr<shared_state> state_;
  unsigned short port_ = 0;
  std::chrono::milliseconds backoff_{0};  // 0 = accepting normally
  std::uint64_t exhausted_ = 0;           // accept failures in this episode
};

}  // namespace d4gr::server
