// One WebSocket connection to one session: a watcher of the session's stream
// and, unless read-only, a source of sensor / speech inputs.
//
// Frames out go through a bounded queue with one write in flight; a reader
// too slow to keep the queue under its bound is closed with 1008 ("slow
// reader"), and if even the close cannot be written it is cut after a grace
// period. Idle connections get a ping at half the idle timeout and are closed
// with 1001 at the timeout. Close codes: 1000 session ended, 1001 idle or
// shutdown, 1003 binary frame, 1008 slow reader, 1009 message too big,
// 4401 token revoked (the token is re-checked every --token-cache-ms).
//
// Resume (`after`): the backlog is paged from the store as the client reads
// (a page when the queue is under half full), so a backlog of any length
// streams in order; only once the pages reach the end does the connection
// join the session's live stream.
//
// Every text frame is handled inside one exception boundary: whatever a
// frame holds, the answer is an error frame and the connection stays.
#pragma once

#include <chrono>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "beast.hpp"
#include "live_session.hpp"
#include "rest_api.hpp"
#include "shared_state.hpp"

namespace d4gr::server {

class websocket_session : public watcher, public std::enable_shared_from_this<websocket_session> {
 public:
  websocket_session(tcp::socket&& socket, std::shared_ptr<shared_state> state, ws_plan plan);
  ~websocket_session() override;

  void run(http::request<http::string_body> req);

  // watcher
  void deliver(std::shared_ptr<const std::string> frame, std::int64_t seq) override;
  void finish(std::uint16_t code, std::string reason, bool urgent) override;
  void caught_up() override;

 private:
  void on_accept(error_code ec);
  void do_read();
  void on_read(error_code ec, std::size_t bytes);
  void handle_text(const std::string& text);
  void send_now(std::shared_ptr<const std::string> frame);  // on the strand
  void do_write();
  void on_write(error_code ec, std::size_t);
  void begin_close(std::uint16_t code, std::string reason, bool urgent = false);  // on the strand
  void do_close();
  void arm_idle_timer();
  void on_idle_timer(error_code ec);
  void fail(error_code ec, const char* what);
  void send_error(const api::Problem& p, const nlohmann::json* id);
  void fetch_backlog();                  // on the strand: the next page of the resume backlog
  void arm_auth_timer();
  void on_auth_timer(error_code ec);

  websocket::stream<beast::tcp_stream> ws_;
  std::shared_ptr<shared_state> state_;
  ws_plan plan_;
  beast::flat_buffer buffer_;
  std::deque<std::shared_ptr<const std::string>> queue_;
  std::size_t queued_bytes_ = 0;
  bool writing_ = false;
  bool closing_ = false;      // close frame sent or about to be
  bool accepted_ = false;
  std::optional<std::pair<std::uint16_t, std::string>> close_after_queue_;
  std::int64_t last_seq_ = 0;  // seq of the last frame queued (for pong)
  net::steady_timer idle_timer_;
  net::steady_timer kill_timer_;
  net::steady_timer auth_timer_;
  std::optional<std::int64_t> backlog_from_;  // resuming: the seq the next page starts after
  bool fetching_ = false;
  // A pong means "everything before it was sent" (clients use a ping to learn
  // they are caught up), so pings wait while the resume backlog is streaming.
  bool caught_up_ = false;
  std::vector<nlohmann::json> deferred_pongs_;
  std::chrono::steady_clock::time_point last_activity_;
  bool ping_outstanding_ = false;
  bool attached_ = false;
};

}  // namespace d4gr::server
