#include "http_session.hpp"

#include "request_target.hpp"
#include "websocket_session.hpp"

namespace d4gr::server {

namespace {

constexpr auto drain_time = std::chrono::seconds(2);
constexpr std::size_t drain_bytes = 64 * 1024 * 1024;

bool valid_request_id(std::string_view s) {
  if (s.empty() || s.size() > 64) return false;
  for (char c : s)
    if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '-' || c == '_' || c == '.'))
      return false;
  return true;
}

std::string next_request_id() {
  static std::atomic<std::uint64_t> counter{0};
  static const std::string prefix = authenticator::new_id("", 4);
  return "req_" + prefix + "_" + std::to_string(++counter);
}

// Errors of the HTTP parser itself (the client sent something that is not
// HTTP/1.1), as opposed to the connection ending or timing out.
bool is_parse_error(const error_code& ec) {
  if (ec.category() != http::make_error_code(http::error::bad_method).category()) return false;
  return ec != http::error::end_of_stream && ec != http::error::partial_message && ec != http::error::need_more &&
         ec != http::error::header_limit && ec != http::error::body_limit && ec != http::error::need_buffer;
}

// Header values are printable ASCII on the wire, but a client may send any
// byte: keep what a JSON string and a log line can carry safely.
std::string header_text(std::string_view v, std::size_t max = 1024) {
  std::string out;
  for (char c : v.substr(0, max))
    if (static_cast<unsigned char>(c) >= 0x20 && static_cast<unsigned char>(c) < 0x7f) out.push_back(c);
  return out;
}

}  // namespace

http_session::http_session(tcp::socket&& socket, std::shared_ptr<shared_state> state, bool over_limit)
    : stream_(std::move(socket)), state_(std::move(state)), over_limit_(over_limit) {
  error_code ec;
  auto ep = stream_.socket().remote_endpoint(ec);
  if (!ec) remote_ = ep.address().to_string();
  state_->stats.http_connections++;
  state_->connections++;
}

http_session::~http_session() {
  state_->stats.http_connections--;
  state_->connections--;
}

void http_session::run() {
  auto self = shared_from_this();
  net::dispatch(stream_.get_executor(), [self] {
    if (!self->over_limit_) return self->do_read();
    api::Problem p{api::errc::too_many_connections, "the server holds as many connections as it may; retry shortly"};
    p.retry_after = 1;
    self->refuse(p, true);
  });
}

void http_session::do_read() {
  if (state_->stopping.load()) return do_close();
  const auto& l = state_->config.limits;
  parser_.emplace();
  parser_->header_limit(static_cast<std::uint32_t>(l.max_header_bytes));
  // No body limit while the header is read (Beast would refuse a large
  // Content-Length before we know the route); on_header sets the route's.
  parser_->body_limit(boost::none);
  stream_.expires_after(std::chrono::seconds(l.http_timeout_s));
  // Read the header first: the body limit depends on the route.
  http::async_read_header(stream_, buffer_, *parser_, beast::bind_front_handler(&http_session::on_header, shared_from_this()));
}

void http_session::on_header(error_code ec, std::size_t) {
  if (ec == http::error::end_of_stream) return do_close();
  if (ec == http::error::header_limit)
    return refuse({api::errc::headers_too_large,
                   "the request line and headers exceed " + std::to_string(state_->config.limits.max_header_bytes) + " bytes"},
                  true);
  if (ec == http::error::body_limit)
    return refuse({api::errc::body_too_large, "the body is larger than allowed for this endpoint"}, true);
  if (is_parse_error(ec))
    return refuse({api::errc::malformed_request, "the request is not valid HTTP/1.1: " + ec.message()}, true);
  if (ec) return;  // timeout, reset: nobody to answer
  std::string error;
  auto plain = plain_request(error);
  if (!plain) return refuse({api::errc::malformed_request, error}, true);
  const std::size_t limit = state_->api.body_limit(plain->method, plain->segments);
  if (auto len = parser_->content_length(); len && *len > limit)
    return refuse({api::errc::body_too_large,
                   "the body has " + std::to_string(*len) + " bytes; at most " + std::to_string(limit) + " are accepted"},
                  true);
  parser_->body_limit(limit);
  http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&http_session::on_read, shared_from_this()));
}

void http_session::on_read(error_code ec, std::size_t) {
  if (ec == http::error::body_limit)
    return refuse({api::errc::body_too_large, "the body is larger than allowed for this endpoint"}, true);
  if (is_parse_error(ec))
    return refuse({api::errc::malformed_request, "the request body is not valid HTTP/1.1 framing: " + ec.message()}, true);
  if (ec) return;
  dispatch_request();
}

std::optional<http_request> http_session::plain_request(std::string& error) const {
  const auto& req = parser_->get();
  auto target = parse_target(req.target());
  if (auto* e = std::get_if<std::string>(&target)) {
    error = *e;
    return std::nullopt;
  }
  auto& t = std::get<RequestTarget>(target);
  http_request r;
  r.method = header_text(req.method_string(), 16);
  r.path = std::move(t.path);
  r.target = std::string(req.target());
  r.segments = std::move(t.segments);
  r.query = std::move(t.query);
  r.authorization = std::string(req[http::field::authorization]);
  r.websocket_protocols = std::string(req[http::field::sec_websocket_protocol]);
  r.origin = header_text(req[http::field::origin], 256);
  r.cors_method = header_text(req[http::field::access_control_request_method], 32);
  r.if_none_match = header_text(req[http::field::if_none_match], 256);
  const auto rid = req["X-Request-Id"];
  r.request_id = valid_request_id(rid) ? std::string(rid) : next_request_id();
  r.remote = remote_;
  return r;
}

void http_session::dispatch_request() {
  state_->active_requests++;
  auto& req = parser_->get();
  std::string error;
  auto parsed = plain_request(error);  // parsed on the header already; cannot fail now
  if (!parsed) {
    state_->active_requests--;
    return refuse({api::errc::malformed_request, error}, true);
  }
  http_request plain = std::move(*parsed);
  const bool keep_alive = req.keep_alive();
  head_ = req.method() == http::verb::head;
  auto self = shared_from_this();
  if (websocket::is_upgrade(req)) {
    auto refuse_fn = [self](http_response r) {
      net::post(self->stream_.get_executor(), [self, r = std::move(r)]() mutable { self->write(std::move(r), true); });
    };
    // Authentication and the session lookup touch the store: off this thread. The
    // connection reads nothing meanwhile; the upgrade resumes on its strand.
    auto accept_fn = [self, plain](ws_plan plan) mutable {
      net::post(self->stream_.get_executor(), [self, plain = std::move(plain), plan = std::move(plan)]() mutable {
        self->state_->api.record(plain, "/v1/sessions/{id}/ws", 101);
        self->state_->active_requests--;
        self->stream_.expires_never();
        std::make_shared<websocket_session>(self->stream_.release_socket(), self->state_, std::move(plan))
            ->run(self->parser_->release());
      });
    };
    state_->api.prepare_websocket(plain, refuse_fn, std::move(accept_fn));
    return;
  }
  plain.body = std::move(req.body());
  state_->api.handle(std::move(plain), [self, keep_alive](http_response r) {
    // Back to this connection's strand, from wherever the answer was made.
    net::post(self->stream_.get_executor(), [self, keep_alive, r = std::move(r)]() mutable {
      self->write(std::move(r), !keep_alive || self->state_->stopping.load());
    });
  });
}

void http_session::refuse(const api::Problem& p, bool close) {
  state_->active_requests++;
  http_request plain;
  plain.request_id = next_request_id();
  plain.method = "GET";
  std::string route = "unmatched";
  if (parser_ && parser_->is_header_done()) {
    std::string ignored;
    if (auto parsed = plain_request(ignored)) {
      route = rest_api::route_of(parsed->segments);
      plain.method = parsed->method;
      plain.path = parsed->path;
      plain.origin = parsed->origin;
      plain.request_id = parsed->request_id;
    }
  }
  state_->api.record(plain, route, p.status());
  http_response r = state_->api.problem_response(p, plain);
  r.headers.emplace_back("X-Request-Id", plain.request_id);
  state_->api.add_cors(plain.origin, r);
  head_ = false;
  write(std::move(r), close);
}

template <class Message>
void http_session::send(std::shared_ptr<Message> msg, bool close) {
  res_ = msg;
  stream_.expires_after(std::chrono::seconds(state_->config.limits.http_timeout_s));
  http::async_write(stream_, *msg, beast::bind_front_handler(&http_session::on_write, shared_from_this(), close));
}

void http_session::write(http_response res, bool close) {
  auto head_fields = [&](auto& out) {
    out.version(11);
    out.result(static_cast<unsigned>(res.status));
    out.set(http::field::server, "d4gr");
    if (!res.content_type.empty()) out.set(http::field::content_type, res.content_type);
    out.set(http::field::cache_control, res.cache_control);
    for (auto& [k, v] : res.headers) out.insert(k, v);
    out.keep_alive(!close);
  };
  if (!res.file.empty()) {
    // Streamed from disk, never read into memory.
    error_code ec;
    http::file_body::value_type body;
    body.open(res.file.c_str(), beast::file_mode::scan, ec);
    if (ec) {
      res = state_->api.problem_response({api::errc::not_found, "the file could not be opened"}, http_request{});
      res.file.clear();
    } else if (head_) {
      auto out = std::make_shared<http::response<http::empty_body>>();
      head_fields(*out);
      out->content_length(body.size());
      return send(out, close);
    } else {
      auto out = std::make_shared<http::response<http::file_body>>();
      head_fields(*out);
      out->body() = std::move(body);
      out->prepare_payload();
      return send(out, close);
    }
  }
  if (head_ || res.status == 304 || res.status == 204) {
    auto out = std::make_shared<http::response<http::empty_body>>();
    head_fields(*out);
    if (head_ && res.status != 304 && res.status != 204) out->content_length(res.body.size());
    return send(out, close);
  }
  auto out = std::make_shared<http::response<http::string_body>>();
  head_fields(*out);
  out->body() = std::move(res.body);
  out->prepare_payload();
  send(out, close);
}

void http_session::on_write(bool close, error_code ec, std::size_t) {
  state_->active_requests--;
  res_.reset();
  head_ = false;
  if (ec) return;
  if (close) return do_close();
  do_read();
}

void http_session::do_close() {
  error_code ec;
  stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  if (ec) return;
  // Unread bytes at close() make the kernel send a reset, which can destroy
  // the answer before the client reads it: read until the client closes.
  stream_.expires_after(drain_time);
  drain();
}

void http_session::drain() {
  stream_.async_read_some(net::buffer(scratch_), [self = shared_from_this()](error_code ec, std::size_t n) {
    self->drained_ += n;
    if (ec || self->drained_ > drain_bytes) return;  // EOF, deadline or enough: the destructor closes
    self->drain();
  });
}

}  // namespace d4gr::server
