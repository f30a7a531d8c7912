#include "listener.hpp"

#include <cerrno>

#include "http_session.hpp"

namespace d4gr::server {

namespace {
constexpr auto first_backoff = std::chrono::milliseconds(50);
constexpr auto max_backoff = std::chrono::milliseconds(1000);

bool out_of_descriptors(const error_code& ec) {
  return ec == net::error::no_descriptors || (ec.category() == boost::system::system_category() && ec.value() == ENFILE) ||
         ec == net::error::no_buffer_space || ec == net::error::no_memory;
}
}  // namespace

listener::listener(net::io_context& ioc, std::shared_ptr<shared_state> state)
    : ioc_(ioc), acceptor_(net::make_strand(ioc)), retry_timer_(acceptor_.get_executor()), state_(std::move(state)) {}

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
    self->retry_timer_.cancel();
  });
}

void listener::do_accept() {
  // Accept a connection, each on its own strand.
  acceptor_.async_accept(net::make_strand(ioc_), beast::bind_front_handler(&listener::on_accept, shared_from_this()));
}

void listener::back_off() {
  backoff_ = backoff_.count() == 0 ? first_backoff : std::min(backoff_ * 2, max_backoff);
  retry_timer_.expires_after(backoff_);
  retry_timer_.async_wait([self = shared_from_this()](error_code ec) {
    if (ec || !self->acceptor_.is_open()) return;
    self->do_accept();
  });
}

void listener::on_accept(error_code ec, tcp::socket socket) {
  if (ec) {
    if (ec == net::error::operation_aborted || !acceptor_.is_open()) return;  // stopped
    if (out_of_descriptors(ec)) {
      if (exhausted_++ == 0)
        state_->log.warn("accept: out of descriptors; backing off until connections close",
                         {{"error", ec.message()}, {"connections", state_->connections.load()}});
      return back_off();
    }
    state_->log.warn("accept failed", {{"error", ec.message()}});  // the logger rate-limits repeats
    return do_accept();
  }
  if (exhausted_ > 0) {
    state_->log.info("accept: descriptors available again", {{"failed_accepts", exhausted_}});
    exhausted_ = 0;
  }
  backoff_ = std::chrono::milliseconds(0);
  const auto open = static_cast<std::size_t>(state_->connections.load());
  const std::size_t bound = state_->config.limits.max_connections;
  error_code ignored;
  if (open >= bound + state_->refusal_margin) {
    socket.close(ignored);  // far over the bound: not even an answer
  } else {
    socket.set_option(tcp::no_delay(true), ignored);
    std::make_shared<http_session>(std::move(socket), state_, /*over_limit=*/open >= bound)->run();
  }
  if (acceptor_.is_open()) do_accept();
}

}  // namespace d4gr::server
