#include "listener.hpp"

#include "http_session.hpp"

namespace d4gr::server {

listener::listener(net::io_context& ioc, std::shared_ptr<shared_state> state)
    : ioc_(ioc), acceptor_(net::make_strand(ioc)), state_(std::move(state)) {}

std::string listener::open(const std::string& address, unsigned short port) {
  error_code ec;
  auto addr = net::ip::make_address(address, ec);
  if (ec) return "bad bind address \"" + address + "\": " + ec.message();
  tcp::endpoint ep{addr, port};
  acceptor_.open(ep.protocol(), ec);
  if (ec) return "open: " + ec.message();
  acceptor_.set_option(net::socket_base::reuse_address(true), ec);
  if (ec) return "set_option: " + ec.message();
  acceptor_.bind(ep, ec);
  if (ec) return "bind " + address + ":" + std::to_string(port) + ": " + ec.message();
  acceptor_.listen(net::socket_base::max_listen_connections, ec);
  if (ec) return "listen: " + ec.message();
  port_ = acceptor_.local_endpoint().port();
  return {};
}

void listener::run() { do_accept(); }

void listener::stop() {
  net::post(acceptor_.get_executor(), [self = shared_from_this()]() {
    error_code ec;
    self->acceptor_.close(ec);
  });
}

void listener::do_accept() {
  // Accept a connection, each on its own strand.
  acceptor_.async_accept(net::make_strand(ioc_), beast::bind_front_handler(&listener::on_accept, shared_from_this()));
}

void listener::on_accept(error_code ec, tcp::socket socket) {
  if (ec) {
    if (ec == net::error::operation_aborted || !acceptor_.is_open()) return;  // stopped
    state_->log.warn("accept failed", {{"error", ec.message()}});
  } else if (static_cast<std::size_t>(state_->connections.load()) >= state_->config.limits.max_connections) {
    error_code ignored;
    socket.close(ignored);  // over the connection bound: refuse at once
  } else {
    socket.set_option(tcp::no_delay(true), ec);
    std::make_shared<http_session>(std::move(socket), state_)->run();
  }
  if (acceptor_.is_open()) do_accept();
}

}  // namespace d4gr::server
