// One open D4GR session on this server: the engine Session, its place in the
// durable log, its watchers (WebSocket connections) and its rate limit.
//
// Threads. Everything here runs on the session's strand, except the engine
// work: an input (sensor event, speech) is taken off the queue, the engine
// call is posted to the worker pool, and its outcome is posted back to the
// strand. While that is in flight `busy_` is set and the strand touches
// neither the engine nor the next input, so the engine needs no mutex and one
// session's planning never holds up another session's I/O. Reads (belief,
// next instruction) are answered from the snapshot of the last acknowledged
// step, never from the engine, so they never wait for a step.
//
// Durability. The events of a step (input first, then question / instruction,
// then the belief summary) are appended to the log in one request; only the
// store's completion callback, posted back to the strand, releases the reply
// and the frames to the watchers. An append the store refuses or fails rolls
// the engine back by replaying the durable log, so a refused input leaves no
// trace anywhere. The same replay restores a session on start: recorded
// decisions are passed to Session::observe, nothing is re-planned.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "config.hpp"
#include "d4gr/api/messages.hpp"
#include "d4gr/session.hpp"
#include "d4gr/storage/store.hpp"
#include "logger.hpp"
#include "metrics.hpp"
#include "net.hpp"

namespace d4gr::server {

// A connection that receives the session's stream (websocket_session).
class watcher {
 public:
  virtual ~watcher() = default;
  // Thread-safe. Queues one frame (JSON text) carrying `seq`.
  virtual void deliver(std::shared_ptr<const std::string> frame, std::int64_t seq) = 0;
  // Thread-safe. Called once after attach() delivered the resume gap: every
  // frame up to the session's last seq has been handed to deliver() before it.
  virtual void caught_up() {}
  // Thread-safe. Sends what is queued, then closes with `code` and `reason`;
  // `urgent` (shutdown) drops the queued frames so the close goes out now.
  virtual void finish(std::uint16_t code, std::string reason, bool urgent = false) = 0;
};

// What every session uses; owned by the server, outlives every session.
struct session_context {
  net::thread_pool& workers;
  net::thread_pool& blocking;  // store reads (resume pages): never on a strand
  storage::Store& store;
  metrics& stats;
  logger& log;
  const Limits& limits;
  std::atomic<bool> accepting{true};       // false once shutdown began
  std::atomic<std::int64_t> in_flight{0};  // inputs accepted and not yet answered
  std::function<void(const std::string& id)> on_ended;  // the manager forgets the session
  // Ownership (replica.hpp). Every append is fenced with replica_id ("" = unfenced); while
  // may_write() is false (the lease is not fresh) inputs are refused with 503. on_lost runs
  // on the session's strand when the store says another replica took the session over.
  std::string replica_id;
  std::function<bool()> may_write;
  std::function<void(const std::string& id)> on_lost;
  // may_write(), true when no replica service is wired in (tools, tests).
  bool lease_fresh() const { return !may_write || may_write(); }

  session_context(net::thread_pool& w, net::thread_pool& b, storage::Store& s, metrics& m, logger& l,
                  const Limits& lim)
      : workers(w), blocking(b), store(s), stats(m), log(l), limits(lim) {}
};

struct step_reply {
  std::optional<api::Problem> problem;
  nlohmann::json body;  // the HTTP reply (without problem)
  std::int64_t last_seq = 0;  // the session's last seq when the reply was made
};
using reply_handler = std::function<void(step_reply)>;

struct session_snapshot {
  std::shared_ptr<const nlohmann::json> belief;            // full belief (with world)
  std::shared_ptr<const nlohmann::json> next_instruction;
  std::int64_t last_seq = 0;
  bool ended = false;
};

class live_session : public std::enable_shared_from_this<live_session> {
 public:
  using strand_type = net::strand<net::io_context::executor_type>;

  live_session(session_context& ctx, strand_type strand, storage::SessionRecord record,
               std::shared_ptr<const Domain> domain);

  // Before the session is shared: rebuilds the engine from `events` (the whole
  // log). An error message when the log cannot be replayed.
  std::optional<std::string> restore(const std::vector<storage::EventRecord>& events);

  const std::string& id() const { return record_.id; }
  const std::string& user_id() const { return record_.user_id; }
  const Domain& domain() const { return *domain_; }
  const std::shared_ptr<const Domain>& domain_ptr() const { return domain_; }

  // Inputs. `done` runs once, on the session's strand.
  void submit_sensor(api::SensorEvent event, nlohmann::json client_id, std::string source, reply_handler done);
  void submit_speech(std::string text, nlohmann::json client_id, std::string source, reply_handler done);
  void submit_end(reply_handler done);

  void snapshot(std::function<void(session_snapshot)> done);

  // Adds a watcher; with `after`, first replays the logged frames after it.
  void attach(std::shared_ptr<watcher> w, std::optional<std::int64_t> after);
  void detach(const watcher* w);
  // Another replica owns the session now (a takeover fenced our append, or the heartbeat's
  // reconcile found it gone): refuse every further input with 503 session_moved, close
  // the watchers with 1012 so they reconnect (and reach the owner), and tell on_lost.
  void relinquish(std::string reason);
  // Shutdown: close every watcher with `code`.
  void close_watchers(std::uint16_t code, std::string reason);
  // After the I/O threads stopped (nothing runs on the strand any more): drop
  // the watchers, which hold this session in turn, so a shutdown cut at its
  // deadline leaves no reference cycle behind.
  void forget_watchers_after_stop() { watchers_.clear(); }

 private:
  enum class input_kind { sensor, speech, end };
  struct input {
    input_kind kind = input_kind::sensor;
    std::vector<SensorReading> readings;
    std::optional<std::int64_t> client_time;
    std::string text;
    nlohmann::json client_id;
    std::string source;
    reply_handler done;
    std::chrono::steady_clock::time_point received;
  };
  // The belief after a step, as JSON, shared by every reader of that step.
  // `world` and `next_instruction` are computed only when someone reads them
  // (an HTTP reply, GET /belief, GET /next-instruction).
  struct view {
    std::shared_ptr<const nlohmann::json> summary;  // belief_json without world
    std::shared_ptr<const nlohmann::json> world;             // null until needed
    std::shared_ptr<const nlohmann::json> next_instruction;  // null until needed
    nlohmann::json full() const;  // summary + world
  };
  struct outcome {
    std::vector<std::pair<std::string, std::string>> events;  // kind, payload (JSON text, api::encode)
    nlohmann::json reply;                                      // HTTP inputs only
    std::vector<nlohmann::json> objects;  // per event: its event object (api::event_json), seq and time unset
    nlohmann::json published;  // HTTP inputs: the step's event objects, numbered, for the reply
    view belief;
    double engine_seconds = 0.0;
    std::optional<std::string> failure;
  };

  void enqueue(input in);
  void pump();
  outcome run_engine(const input& in);  // worker thread, busy_ set
  void on_engine_done(std::shared_ptr<input> in, std::shared_ptr<outcome> out);
  void on_durable(std::shared_ptr<input> in, std::shared_ptr<outcome> out, std::int64_t first_seq,
                  std::vector<std::shared_ptr<const std::string>> frames, storage::Status status);
  void finish_input(input& in, step_reply reply);
  void rebuild_then_resume();  // roll the engine back to the durable log
  // The step of `in` is not made durable: answer `problem`, then go on (strand).
  void refuse_step(input& in, api::Problem problem);
  void relinquish_now(const std::string& reason);  // strand
  void attach_from(std::shared_ptr<watcher> w, std::int64_t from);  // strand
  void serve_reads();          // strand, not busy: answer the reads that waited
  std::optional<std::string> replay(const std::vector<storage::EventRecord>& events);  // engine side
  void refresh_snapshots();                                                            // engine side
  bool take_token(int& retry_after);
  void broadcast(const std::vector<std::shared_ptr<const std::string>>& frames, std::int64_t first_seq);

  session_context& ctx_;
  strand_type strand_;
  storage::SessionRecord record_;
  std::shared_ptr<const Domain> domain_;

  // Engine side: touched by a worker while busy_, or before the session is shared.
  std::unique_ptr<Session> engine_;
  std::optional<StepInference> last_inference_;
  view engine_view_;

  // Strand side.
  bool busy_ = false;
  bool ended_ = false;
  bool moved_ = false;  // relinquished: another replica owns the session
  std::int64_t last_seq_ = 0;
  std::deque<input> queue_;
  std::vector<std::function<void(session_snapshot)>> reads_;  // waiting for the step in flight
  view view_;
  std::vector<std::shared_ptr<watcher>> watchers_;
  double tokens_ = 0.0;
  std::chrono::steady_clock::time_point refilled_;
};

}  // namespace d4gr::server
