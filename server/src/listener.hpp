// Accepts TCP connections and hands each to an http_session on its own strand.
#pragma once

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

  net::io_context& ioc_;
  tcp::acceptor acceptor_;
  std::shared_ptr<shared_state> state_;
  unsigned short port_ = 0;
};

}  // namespace d4gr::server
