#include "websocket_session.hpp"

#include "d4gr/api/event_log.hpp"
#include "d4gr/api/messages.hpp"

namespace d4gr::server {

using nlohmann::json;

namespace {
constexpr auto kill_grace = std::chrono::seconds(5);  // a close that cannot be written is cut after this
}

websocket_session::websocket_session(tcp::socket&& socket, std::shared_ptr<shared_state> state, ws_plan plan)
    : ws_(std::move(socket)),
      state_(std::move(state)),
      plan_(std::move(plan)),
      idle_timer_(ws_.get_executor()),
      kill_timer_(ws_.get_executor()),
      auth_timer_(ws_.get_executor()),
      last_activity_(std::chrono::steady_clock::now()) {
  state_->connections++;
}

websocket_session::~websocket_session() {
  state_->connections--;
  if (accepted_) state_->stats.websocket_connections--;
}

void websocket_session::run(http::request<http::string_body> req) {
  const auto& l = state_->config.limits;
  // Our own idle timer (with pings) closes idle sockets with a close code;
  // Beast's timeout only guards the handshake and the close.
  websocket::stream_base::timeout t{};
  t.handshake_timeout = std::chrono::seconds(10);
  t.idle_timeout = websocket::stream_base::none();
  t.keep_alive_pings = false;
  ws_.set_option(t);
  ws_.read_message_max(l.ws_max_message_bytes);
  if (l.ws_send_buffer > 0) {
    // A small kernel buffer makes the write queue, not the kernel, absorb a slow reader.
    error_code ec;
    beast::get_lowest_layer(ws_).socket().set_option(
        net::socket_base::send_buffer_size(static_cast<int>(l.ws_send_buffer)), ec);
  }
  ws_.set_option(websocket::stream_base::decorator([proto = plan_.subprotocol](websocket::response_type& res) {
    res.set(http::field::server, "d4gr");
    if (!proto.empty()) res.set(http::field::sec_websocket_protocol, proto);
  }));
  ws_.control_callback([this](websocket::frame_type kind, beast::string_view) {
    last_activity_ = std::chrono::steady_clock::now();
    if (kind == websocket::frame_type::pong) ping_outstanding_ = false;
  });
  // Accept the upgrade.
  ws_.async_accept(req, beast::bind_front_handler(&websocket_session::on_accept, shared_from_this()));
}

void websocket_session::on_accept(error_code ec) {
  if (ec) return fail(ec, "accept");
  accepted_ = true;
  state_->stats.websocket_connections++;
  state_->join(this, std::static_pointer_cast<watcher>(shared_from_this()));
  state_->log.info("websocket open", {{"request_id", plan_.request_id},
                                      {"session_id", plan_.session->id()},
                                      {"token_id", plan_.token_id},
                                      {"read_only", plan_.read_only}});
  if (plan_.after) {
    backlog_from_ = *plan_.after;
    fetch_backlog();
  } else {
    attached_ = true;
    plan_.session->attach(shared_from_this(), std::nullopt);
  }
  if (state_->stopping.load()) begin_close(1001, "server shutting down");
  arm_idle_timer();
  arm_auth_timer();
  do_read();
}

void websocket_session::fetch_backlog() {
  if (fetching_ || !backlog_from_ || closing_ || close_after_queue_) return;
  const auto& l = state_->config.limits;
  const std::int64_t page = std::max<std::int64_t>(
      1, std::min<std::int64_t>(l.max_page, static_cast<std::int64_t>(l.ws_queue_messages / 2)));
  fetching_ = true;
  // The read runs on the blocking pool, never on this connection's strand.
  auto& svc = state_->api.services();
  net::post(svc.blocking, [self = shared_from_this(), &svc, from = *backlog_from_, page]() {
    std::vector<storage::EventRecord> rows;
    bool failed = false;
    try {
      rows = svc.store.history(self->plan_.session->id(), from, page);
    } catch (const std::exception& ex) {
      failed = true;
      svc.log.error("resume: history read failed", {{"session_id", self->plan_.session->id()}, {"error", ex.what()}});
    }
    net::post(self->ws_.get_executor(), [self, rows = std::move(rows), failed, page]() {
      self->fetching_ = false;
      if (failed) return self->begin_close(1011, "the history could not be read; reconnect with after=" +
                                                     std::to_string(*self->backlog_from_));
      for (const auto& e : rows) {
        self->send_now(std::make_shared<const std::string>(api::event_text(e.seq, e.time_ms, e.kind, e.payload)));
        self->last_seq_ = e.seq;
        self->backlog_from_ = e.seq;
      }
      if (static_cast<std::int64_t>(rows.size()) < page) {
        // The end of what is durable: join the live stream from here (the
        // session sends what was appended since, then every new frame).
        const auto from = *self->backlog_from_;
        self->backlog_from_.reset();
        if (self->closing_ || self->close_after_queue_) return;
        self->attached_ = true;
        self->plan_.session->attach(self, from);
        return;
      }
      if (self->queue_.size() < self->state_->config.limits.ws_queue_messages / 2) self->fetch_backlog();
    });
  });
}

void websocket_session::arm_auth_timer() {
  const auto period = std::chrono::milliseconds(std::max(200, state_->config.token_cache_ms));
  auth_timer_.expires_after(period);
  auth_timer_.async_wait(beast::bind_front_handler(&websocket_session::on_auth_timer, shared_from_this()));
}

void websocket_session::on_auth_timer(error_code ec) {
  if (ec || closing_ || close_after_queue_) return;
  // The lookup may read the store: on the blocking pool, the verdict back on the strand.
  auto& svc = state_->api.services();
  net::post(svc.blocking, [self = shared_from_this(), &svc]() {
    bool valid = true;
    try {
      valid = svc.auth.authenticate(self->plan_.token_secret).has_value();
    } catch (const std::exception& ex) {
      svc.log.warn("websocket token re-check failed", {{"error", ex.what()}});  // keep it; check again
    }
    net::post(self->ws_.get_executor(), [self, valid]() {
      if (self->closing_ || self->close_after_queue_) return;
      if (!valid) {
        self->state_->log.info("websocket closed: token revoked",
                               {{"session_id", self->plan_.session->id()}, {"token_id", self->plan_.token_id}});
        return self->begin_close(4401, "the token was revoked", /*urgent=*/true);
      }
      self->arm_auth_timer();
    });
  });
}

void websocket_session::do_read() {
  // Read a message.
  ws_.async_read(buffer_, beast::bind_front_handler(&websocket_session::on_read, shared_from_this()));
}

void websocket_session::on_read(error_code ec, std::size_t) {
  if (ec) {
    // The connection is over (closed, cut, too big, timed out): leave everything.
    if (attached_) {
      plan_.session->detach(this);
      attached_ = false;
    }
    state_->leave(this);
    idle_timer_.cancel();
    kill_timer_.cancel();
    auth_timer_.cancel();
    if (ec == websocket::error::message_too_big)
      state_->log.info("websocket message too big: closed with 1009",
                       {{"session_id", plan_.session->id()}, {"limit", state_->config.limits.ws_max_message_bytes}});
    else if (ec != websocket::error::closed)
      state_->log.debug("websocket ended", {{"session_id", plan_.session->id()}, {"error", ec.message()}});
    return;
  }
  last_activity_ = std::chrono::steady_clock::now();
  state_->stats.ws_messages_in++;
  if (!ws_.got_text()) {
    buffer_.consume(buffer_.size());
    begin_close(1003, "binary frames are not supported; send JSON text");
    return do_read();
  }
  std::string text = beast::buffers_to_string(buffer_.data());
  buffer_.consume(buffer_.size());
  if (!closing_ && !close_after_queue_) {
    try {
      handle_text(text);
    } catch (const std::exception& ex) {
      // The parsers are total; this is the last guard of the transport.
      state_->log.error("websocket frame failed", {{"session_id", plan_.session->id()}, {"error", ex.what()}});
      send_error({api::errc::internal, "the frame could not be handled"}, nullptr);
    }
  }
  do_read();
}

void websocket_session::send_error(const api::Problem& p, const json* id) {
  send_now(std::make_shared<const std::string>(
      api::ws_error_json(p, id, last_seq_).dump(-1, ' ', false, json::error_handler_t::replace)));
}

void websocket_session::handle_text(const std::string& text) {
  const auto& l = state_->config.limits;
  api::JsonLimits limits;
  limits.max_depth = l.max_json_depth;
  limits.max_string = l.max_string_length;
  limits.max_speech = l.max_speech_length;
  auto doc = api::parse_document(text, limits);
  if (!doc) return send_error(doc.problem(), nullptr);
  auto env = api::parse_envelope(*doc, limits);
  if (!env) {
    const json* id = doc->is_object() && doc->contains("id") ? &(*doc)["id"] : nullptr;
    return send_error(env.problem(), id);
  }
  const json id = env->id;
  if (env->type == "ping") {
    if (!caught_up_) {
      if (deferred_pongs_.size() < 16) deferred_pongs_.push_back(id);  // a ping flood while resuming is not queued
      return;
    }
    json pong{{"type", "pong"}, {"last_seq", last_seq_}};
    if (!id.is_null()) pong["id"] = id;
    return send_now(std::make_shared<const std::string>(pong.dump()));
  }
  if (!plan_.session) return;
  if (plan_.read_only)
    return send_error({api::errc::forbidden, "this connection is read-only (a caregiver token watches, it does not send)"},
                      &id);
  static constexpr std::string_view extra[] = {"type", "id"};
  auto self = shared_from_this();
  auto on_reply = [self, id](step_reply r) {
    // Success needs no reply here: the ack reaches this connection with the stream.
    if (r.problem)
      self->deliver(std::make_shared<const std::string>(
                        api::ws_error_json(*r.problem, &id, r.last_seq).dump(-1, ' ', false, json::error_handler_t::replace)),
                    -1);
  };
  if (env->type == "sensor") {
    auto ev = api::parse_sensor_event(*doc, plan_.session->domain(), extra);
    if (!ev) return send_error(ev.problem(), &id);
    plan_.session->submit_sensor(std::move(ev.value()), id, "ws", std::move(on_reply));
  } else {
    auto sp = api::parse_speech(*doc, limits, extra);
    if (!sp) return send_error(sp.problem(), &id);
    plan_.session->submit_speech(std::move(sp->text), id, "ws", std::move(on_reply));
  }
}

void websocket_session::deliver(std::shared_ptr<const std::string> frame, std::int64_t seq) {
  net::post(ws_.get_executor(), [self = shared_from_this(), frame = std::move(frame), seq]() mutable {
    if (seq > self->last_seq_) self->last_seq_ = seq;
    self->send_now(std::move(frame));
  });
}

void websocket_session::caught_up() {
  net::post(ws_.get_executor(), [self = shared_from_this()]() {
    self->caught_up_ = true;
    auto pongs = std::move(self->deferred_pongs_);
    self->deferred_pongs_.clear();
    for (const auto& id : pongs) {
      json pong{{"type", "pong"}, {"last_seq", self->last_seq_}};
      if (!id.is_null()) pong["id"] = id;
      self->send_now(std::make_shared<const std::string>(pong.dump()));
    }
  });
}

void websocket_session::finish(std::uint16_t code, std::string reason, bool urgent) {
  net::post(ws_.get_executor(), [self = shared_from_this(), code, reason = std::move(reason), urgent]() mutable {
    self->begin_close(code, std::move(reason), urgent);
  });
}

void websocket_session::send_now(std::shared_ptr<const std::string> frame) {
  if (closing_ || close_after_queue_ || !accepted_) return;
  const auto& l = state_->config.limits;
  if (queue_.size() >= l.ws_queue_messages || queued_bytes_ + frame->size() > l.ws_queue_bytes) {
    // A slow reader: drop what is queued (keep the frame being written) and close.
    state_->stats.ws_closed_slow++;
    state_->log.warn("websocket slow reader closed", {{"session_id", plan_.session->id()}, {"queued", queue_.size()}});
    while (queue_.size() > (writing_ ? 1u : 0u)) {
      queued_bytes_ -= queue_.back()->size();
      queue_.pop_back();
    }
    return begin_close(1008, "write queue full: the client reads too slowly");
  }
  queued_bytes_ += frame->size();
  queue_.push_back(std::move(frame));
  if (!writing_) do_write();
}

void websocket_session::do_write() {
  writing_ = true;
  ws_.text(true);
  // Write the oldest frame.
  ws_.async_write(net::buffer(*queue_.front()), beast::bind_front_handler(&websocket_session::on_write, shared_from_this()));
}

void websocket_session::on_write(error_code ec, std::size_t) {
  writing_ = false;
  if (ec) {
    queue_.clear();
    queued_bytes_ = 0;
    return fail(ec, "write");
  }
  state_->stats.ws_messages_out++;
  queued_bytes_ -= queue_.front()->size();
  queue_.pop_front();
  if (backlog_from_ && queue_.size() < state_->config.limits.ws_queue_messages / 2) fetch_backlog();
  if (!queue_.empty()) return do_write();
  if (close_after_queue_ && !closing_) do_close();
}

void websocket_session::begin_close(std::uint16_t code, std::string reason, bool urgent) {
  if (urgent) {
    // Keep only the frame being written: the close frame goes out right after it.
    while (queue_.size() > (writing_ ? 1u : 0u)) {
      queued_bytes_ -= queue_.back()->size();
      queue_.pop_back();
    }
    backlog_from_.reset();
  }
  if (closing_ || close_after_queue_) return;
  close_after_queue_ = std::make_pair(code, std::move(reason));
  if (!accepted_) return;
  // If even the close cannot be written in time, cut the socket.
  kill_timer_.expires_after(kill_grace);
  kill_timer_.async_wait([self = shared_from_this()](error_code ec) {
    if (ec) return;
    error_code ignored;
    beast::get_lowest_layer(self->ws_).socket().close(ignored);
  });
  if (!writing_ && queue_.empty()) do_close();
}

void websocket_session::do_close() {
  closing_ = true;
  idle_timer_.cancel();
  const auto [code, reason] = *close_after_queue_;
  // Send the close frame; the pending read completes when the peer answers.
  ws_.async_close(websocket::close_reason(static_cast<websocket::close_code>(code), reason), [self = shared_from_this()](error_code ec) {
    if (ec) self->fail(ec, "close");
  });
}

void websocket_session::arm_idle_timer() {
  const auto idle = std::chrono::seconds(state_->config.limits.ws_idle_timeout_s);
  idle_timer_.expires_after(std::max<std::chrono::steady_clock::duration>(idle / 4, std::chrono::milliseconds(250)));
  idle_timer_.async_wait(beast::bind_front_handler(&websocket_session::on_idle_timer, shared_from_this()));
}

void websocket_session::on_idle_timer(error_code ec) {
  if (ec || closing_) return;
  const auto idle = std::chrono::seconds(state_->config.limits.ws_idle_timeout_s);
  const auto quiet = std::chrono::steady_clock::now() - last_activity_;
  if (quiet >= idle) {
    state_->log.info("websocket idle timeout", {{"session_id", plan_.session->id()}, {"request_id", plan_.request_id}});
    return begin_close(1001, "idle timeout: no message or pong for " +
                                 std::to_string(state_->config.limits.ws_idle_timeout_s) + " s");
  }
  if (quiet >= idle / 2 && !ping_outstanding_ && !close_after_queue_) {
    ping_outstanding_ = true;
    ws_.async_ping({}, [self = shared_from_this()](error_code e) {
      if (e) self->fail(e, "ping");
    });
  }
  arm_idle_timer();
}

void websocket_session::fail(error_code ec, const char* what) {
  if (ec == net::error::operation_aborted || ec == websocket::error::closed) return;
  state_->log.debug("websocket error", {{"what", what}, {"error", ec.message()}});
}

}  // namespace d4gr::server
