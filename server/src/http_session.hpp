// One HTTP/1.1 connection: reads a request (header first, so the body limit
// can follow the route), answers it through rest_api, and either keeps the
// connection alive or hands the socket to a websocket_session on upgrade.
// One request at a time per connection; every read and write has a deadline.
//
// The boundary of the HTTP transport: anything Beast cannot parse (request
// line, header framing, Content-Length with chunked, a length out of range)
// and any target parse_target refuses is answered 400 malformed_request and
// the connection closed. A refusal that closes the connection while the client
// is still sending (413) closes gracefully: send, shut down our side, then read
// and discard for a moment, so the client sees the answer instead of a reset.
#pragma once

#include <memory>
#include <optional>

#include "beast.hpp"
#include "rest_api.hpp"
#include "shared_state.hpp"

namespace d4gr::server {

class http_session : public std::enable_shared_from_this<http_session> {
 public:
  // `over_limit`: the server holds its connection bound; answer 503 and close.
  http_session(tcp::socket&& socket, std::shared_ptr<shared_state> state, bool over_limit = false);
  ~http_session();

  void run();

 private:
  void do_read();
  void on_header(error_code ec, std::size_t);
  void on_read(error_code ec, std::size_t);
  void dispatch_request();
  void refuse(const api::Problem& p, bool close);
  void write(http_response res, bool close);
  template <class Message>
  void send(std::shared_ptr<Message> msg, bool close);
  void on_write(bool close, error_code ec, std::size_t);
  void do_close();
  void drain();  // after shutdown(send): read and discard until EOF or the deadline
  std::optional<http_request> plain_request(std::string& error) const;

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::shared_ptr<shared_state> state_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::shared_ptr<void> res_;  // the response being written
  std::string remote_;
  bool over_limit_ = false;
  bool head_ = false;  // the request being answered is a HEAD
  std::size_t drained_ = 0;
  std::array<char, 16 * 1024> scratch_{};
};

}  // namespace d4gr::server
