// One HTTP/1.1 connection: reads a request (header first, so the body limit
// can follow the route), answers it through rest_api, and either keeps the
// connection alive or hands the socket to a websocket_session on upgrade.
// One request at a time per connection; every read and write has a deadline.
#pragma once

#include <memory>
#include <optional>

#include "beast.hpp"
#include "rest_api.hpp"
#include "shared_state.hpp"

namespace d4gr::server {

class http_session : public std::enable_shared_from_this<http_session> {
 public:
  http_session(tcp::socket&& socket, std::shared_ptr<shared_state> state);
  ~http_session();
  void run();

 private:
  void do_read();
  void on_header(error_code ec, std::size_t);
  void on_read(error_code ec, std::size_t);
  void dispatch_request();
  void refuse(const api::Problem& p, bool close);
  void write(http_response res, bool close);
  void on_write(bool close, error_code ec, std::size_t);
  void do_close();
  http_request plain_request() const;

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::shared_ptr<shared_state> state_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::shared_ptr<http::response<http::string_body>> res_;
  std::string remote_;
  bool counted_ = false;
};

}  // namespace d4gr::server
