#include "http_session.hpp"

#include "websocket_session.hpp"

namespace d4gr::server {

namespace {

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

std::string url_decode(std::string_view s, bool plus_is_space) {
  std::string out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size()) {
      int h = hex_value(s[i + 1]), l = hex_value(s[i + 2]);
      if (h >= 0 && l >= 0) {
        out.push_back(static_cast<char>(h * 16 + l));
        i += 2;
        continue;
      }
    }
    out.push_back(plus_is_space && s[i] == '+' ? ' ' : s[i]);
  }
  return out;
}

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

}  // namespace

http_session::http_session(tcp::socket&& socket, std::shared_ptr<shared_state> state)
    : stream_(std::move(socket)), state_(std::move(state)) {
  error_code ec;
  auto ep = stream_.socket().remote_endpoint(ec);
  if (!ec) remote_ = ep.address().to_string();
  state_->stats.http_connections++;
  state_->connections++;
  counted_ = true;
}

http_session::~http_session() {
  if (counted_) {
    state_->stats.http_connections--;
    state_->connections--;
  }
}

void http_session::run() {
  net::dispatch(stream_.get_executor(), beast::bind_front_handler(&http_session::do_read, shared_from_this()));
}

void http_session::do_read() {
  if (state_->stopping.load()) return do_close();
  const auto& l = state_->config.limits;
  parser_.emplace();
  parser_->header_limit(static_cast<std::uint32_t>(l.max_header_bytes));
  parser_->body_limit(std::max(l.max_body_bytes, l.max_domain_bytes));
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
  if (ec) return;  // timeout, reset, garbage: drop the connection
  const auto& req = parser_->get();
  const auto& l = state_->config.limits;
  const bool domain_put = req.method() == http::verb::put && req.target().starts_with("/v1/domains/");
  const std::size_t limit = domain_put ? l.max_domain_bytes : l.max_body_bytes;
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
  if (ec) return;
  dispatch_request();
}

http_request http_session::plain_request() const {
  http_request r;
  const auto& req = parser_->get();
  r.method = std::string(req.method_string());
  r.target = std::string(req.target());
  const std::string_view target = req.target();
  const auto q = target.find('?');
  r.path = url_decode(target.substr(0, q), false);
  if (q != std::string_view::npos) {
    std::string_view rest = target.substr(q + 1);
    while (!rest.empty()) {
      auto amp = rest.find('&');
      std::string_view kv = rest.substr(0, amp);
      auto eq = kv.find('=');
      std::string k = url_decode(kv.substr(0, eq), true);
      std::string v = eq == std::string_view::npos ? std::string() : url_decode(kv.substr(eq + 1), true);
      if (!k.empty()) r.query.emplace(std::move(k), std::move(v));
      if (amp == std::string_view::npos) break;
      rest = rest.substr(amp + 1);
    }
  }
  r.authorization = std::string(req[http::field::authorization]);
  r.websocket_protocols = std::string(req[http::field::sec_websocket_protocol]);
  const auto rid = req["X-Request-Id"];
  r.request_id = valid_request_id(rid) ? std::string(rid) : next_request_id();
  r.remote = remote_;
  return r;
}

void http_session::dispatch_request() {
  state_->active_requests++;
  auto& req = parser_->get();
  http_request plain = plain_request();
  const bool keep_alive = req.keep_alive();
  auto self = shared_from_this();
  if (websocket::is_upgrade(req)) {
    auto refuse_fn = [self](http_response r) {
      net::post(self->stream_.get_executor(), [self, r = std::move(r)]() mutable { self->write(std::move(r), true); });
    };
    auto plan = state_->api.prepare_websocket(plain, refuse_fn);
    if (!plan) return;
    state_->api.record(plain, "/v1/sessions/{id}/ws", 101);
    state_->active_requests--;
    stream_.expires_never();
    std::make_shared<websocket_session>(stream_.release_socket(), state_, std::move(*plan))->run(parser_->release());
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
  if (parser_ && parser_->is_header_done()) {
    plain.method = std::string(parser_->get().method_string());
    plain.path = url_decode(std::string_view(parser_->get().target()).substr(0, parser_->get().target().find('?')), false);
  }
  state_->api.record(plain, rest_api::route_of(plain.method, plain.path), p.status());
  http_response r = state_->api.problem_response(p, plain);
  r.headers.emplace_back("X-Request-Id", plain.request_id);
  write(std::move(r), close);
}

void http_session::write(http_response res, bool close) {
  auto out = std::make_shared<http::response<http::string_body>>();
  out->version(11);
  out->result(static_cast<unsigned>(res.status));
  out->set(http::field::server, "d4gr");
  out->set(http::field::content_type, res.content_type);
  out->set(http::field::cache_control, "no-store");
  for (auto& [k, v] : res.headers) out->set(k, v);
  out->body() = std::move(res.body);
  out->keep_alive(!close);
  out->prepare_payload();
  res_ = out;
  stream_.expires_after(std::chrono::seconds(state_->config.limits.http_timeout_s));
  // Write the response.
  http::async_write(stream_, *res_, beast::bind_front_handler(&http_session::on_write, shared_from_this(), close));
}

void http_session::on_write(bool close, error_code ec, std::size_t) {
  state_->active_requests--;
  res_.reset();
  if (ec) return;
  if (close) return do_close();
  do_read();
}

void http_session::do_close() {
  error_code ec;
  stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
}

}  // namespace d4gr::server
