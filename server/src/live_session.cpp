#include "live_session.hpp"

#include <cmath>

#include "d4gr/api/event_log.hpp"
#include "store_status.hpp"

namespace d4gr::server {

using nlohmann::json;

namespace {

std::int64_t now_ms() {
  using namespace std::chrono;
  return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

SessionConfig config_of(const storage::SessionRecord& r) {
  SessionConfig c;
  if (auto p = policy_from_string(r.policy)) c.policy = *p;
  c.sensor_reliability = r.sensor_reliability;
  // The recognizer the session started with: sessions written before presets
  // were recorded ran the paper's recognizer, and replay must use it again.
  const json config = json::parse(r.config, nullptr, false);
  const std::string preset = config.is_object() ? config.value("preset", std::string("paper")) : std::string("paper");
  if (auto rc = RecognitionConfig::preset(preset)) c.recognition = *rc;
  return c;
}

}  // namespace

live_session::live_session(session_context& ctx, strand_type strand, storage::SessionRecord record,
                           std::shared_ptr<const Domain> domain)
    : ctx_(ctx),
      strand_(std::move(strand)),
      record_(std::move(record)),
      domain_(std::move(domain)),
      tokens_(ctx.limits.events_burst),
      refilled_(std::chrono::steady_clock::now()) {}

// ---- engine side ----

std::optional<std::string> live_session::replay(const std::vector<storage::EventRecord>& events) {
  engine_ = std::make_unique<Session>(domain_, config_of(record_), static_cast<std::uint64_t>(record_.seed));
  last_inference_.reset();
  // The whole log through the codec first: a row it refuses stops the replay.
  std::vector<api::LoggedEvent> logged;
  logged.reserve(events.size());
  for (const auto& e : events) {
    auto v = api::decode(*domain_, e.kind, e.payload);
    if (!v) {
      const auto& p = v.problem();
      std::string msg = "seq " + std::to_string(e.seq) + ": " + p.detail;
      if (!p.field.empty()) msg += " (at " + p.field + ")";
      return msg;
    }
    logged.push_back(std::move(v.value()));
  }
  const api::BeliefLogged* last_belief = nullptr;
  try {
    for (std::size_t i = 0; i < logged.size(); ++i) {
      const auto& e = events[i];
      if (const auto* b = std::get_if<api::BeliefLogged>(&logged[i])) {
        last_belief = b;
      } else if (std::holds_alternative<api::EndLogged>(logged[i])) {
        break;
      } else if (const auto* s = std::get_if<api::SensorLogged>(&logged[i])) {
        // The decision recorded for this step is in its belief event.
        const api::BeliefLogged* recorded = nullptr;
        for (std::size_t k = i + 1; k < logged.size() && !api::is_input_kind(api::kind_of(logged[k])); ++k)
          if ((recorded = std::get_if<api::BeliefLogged>(&logged[k]))) break;
        if (!recorded) return "seq " + std::to_string(e.seq) + ": no recorded decision for this sensor event";
        StepOutcome o = engine_->observe(s->readings, recorded->decision);
        last_inference_ = std::move(o.inference);
      } else if (const auto* sp = std::get_if<api::SpeechLogged>(&logged[i])) {
        AnswerOutcome a = engine_->answer(sp->text);
        if (sp->applied != a.applied) return "seq " + std::to_string(e.seq) + ": the answer replays differently";
      }
    }
  } catch (const std::exception& ex) {
    return std::string("replay failed: ") + ex.what();
  }
  refresh_snapshots();
  // Self-check: the replayed belief must be the one that was acknowledged.
  if (last_belief && *engine_view_.summary != last_belief->summary)
    ctx_.log.warn("restored belief differs from the logged one", {{"session_id", record_.id}});
  return std::nullopt;
}

void live_session::refresh_snapshots() {
  auto summary = std::make_shared<const json>(
      api::belief_json(*engine_, last_inference_ ? &*last_inference_ : nullptr, /*with_world=*/false));
  engine_view_.summary = std::move(summary);
  engine_view_.world.reset();
  engine_view_.next_instruction.reset();
}

json live_session::view::full() const {
  json j = summary ? *summary : json::object();
  if (world) j["world"] = *world;
  return j;
}

std::optional<std::string> live_session::restore(const std::vector<storage::EventRecord>& events) {
  auto err = replay(events);
  if (err) return err;
  last_seq_ = events.empty() ? 0 : events.back().seq;
  view_ = engine_view_;
  ended_ = record_.status == storage::SessionStatus::ended;
  return std::nullopt;
}

live_session::outcome live_session::run_engine(const input& in) {
  outcome out;
  const auto t0 = std::chrono::steady_clock::now();
  const bool http = in.source == "http";
  auto log = [&](api::LoggedEvent e) {
    auto row = api::encode(*domain_, e);
    // The event object is built here, off the strand; the strand only numbers it.
    out.objects.push_back(api::event_json(0, 0, row.kind, row.payload));
    out.events.emplace_back(std::move(row.kind), std::move(row.payload));
  };
  // The decision asked or told, then the belief summary with this step's decision.
  auto log_decision = [&](const Decision& d) {
    if (d.question) log(api::QuestionLogged{*d.question});
    if (d.instruction) log(api::InstructionLogged{*d.instruction});
  };
  auto log_belief = [&](const Decision& d, bool step_completed, bool closed_unanswered) {
    log(api::BeliefLogged{d, step_completed, closed_unanswered, in.client_id, *engine_view_.summary});
  };
  try {
    if (in.kind == input_kind::sensor) {
      StepOutcome o = engine_->observe(in.readings);
      last_inference_ = o.inference;
      log(api::SensorLogged{in.readings, in.client_time, in.client_id, in.source});
      log_decision(o.decision);
      refresh_snapshots();
      if (http) engine_view_.world = std::make_shared<const json>(api::world_json(*engine_));
      log_belief(o.decision, o.step_completed, o.closed_unanswered);
      if (http)
        out.reply = {{"decision", api::decision_json(*domain_, o.decision)},
                     {"step_completed", o.step_completed},
                     {"closed_unanswered", o.closed_unanswered}};
    } else {
      AnswerOutcome a = engine_->answer(in.text);
      log(api::SpeechLogged{in.text, a.answer, a.applied, in.client_id, in.source});
      if (a.applied) {
        log_decision(a.decision);
        refresh_snapshots();
        if (http) engine_view_.world = std::make_shared<const json>(api::world_json(*engine_));
        log_belief(a.decision, a.step_completed, false);
      }
      if (http)
        out.reply = {{"answer", to_string(a.answer)},
                     {"applied", a.applied},
                     {"decision", api::decision_json(*domain_, a.decision)},
                     {"step_completed", a.step_completed}};
    }
  } catch (const std::exception& ex) {
    out.failure = ex.what();
  }
  out.belief = engine_view_;
  out.engine_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

// ---- strand side ----

bool live_session::take_token(int& retry_after) {
  const auto now = std::chrono::steady_clock::now();
  const double rate = ctx_.limits.events_per_second;
  tokens_ = std::min(ctx_.limits.events_burst, tokens_ + rate * std::chrono::duration<double>(now - refilled_).count());
  refilled_ = now;
  if (tokens_ >= 1.0) {
    tokens_ -= 1.0;
    return true;
  }
  retry_after = std::max(1, static_cast<int>(std::ceil((1.0 - tokens_) / rate)));
  return false;
}

void live_session::enqueue(input in) {
  net::dispatch(strand_, [self = shared_from_this(), in = std::move(in)]() mutable {
    auto refuse = [&](api::Problem p) { in.done(step_reply{std::move(p), {}, self->last_seq_}); };
    if (!self->ctx_.accepting.load()) return refuse({api::errc::shutting_down, "the server is shutting down"});
    if (self->moved_) return refuse(moved_problem(self->record_.id));
    if (self->ended_) return refuse({api::errc::session_ended, "session " + self->record_.id + " has ended"});
    if (in.kind != input_kind::end) {
      if (self->queue_.size() >= self->ctx_.limits.session_queue) {
        api::Problem p{api::errc::rate_limited, "too many inputs are waiting for this session"};
        p.retry_after = 1;
        self->ctx_.stats.rate_limited++;
        return refuse(std::move(p));
      }
      int retry = 1;
      if (!self->take_token(retry)) {
        api::Problem p{api::errc::rate_limited,
                       "more than " + std::to_string(self->ctx_.limits.events_per_second) +
                           " events per second for this session"};
        p.retry_after = retry;
        self->ctx_.stats.rate_limited++;
        return refuse(std::move(p));
      }
    }
    self->ctx_.in_flight++;
    self->queue_.push_back(std::move(in));
    self->pump();
  });
}

void live_session::submit_sensor(api::SensorEvent event, json client_id, std::string source, reply_handler done) {
  input in;
  in.kind = input_kind::sensor;
  in.readings = std::move(event.readings);
  in.client_time = event.time_ms;
  in.client_id = std::move(client_id);
  in.source = std::move(source);
  in.done = std::move(done);
  in.received = std::chrono::steady_clock::now();
  enqueue(std::move(in));
}

void live_session::submit_speech(std::string text, json client_id, std::string source, reply_handler done) {
  input in;
  in.kind = input_kind::speech;
  in.text = std::move(text);
  in.client_id = std::move(client_id);
  in.source = std::move(source);
  in.done = std::move(done);
  in.received = std::chrono::steady_clock::now();
  enqueue(std::move(in));
}

void live_session::submit_end(reply_handler done) {
  input in;
  in.kind = input_kind::end;
  in.source = "http";
  in.done = std::move(done);
  in.received = std::chrono::steady_clock::now();
  enqueue(std::move(in));
}

void live_session::finish_input(input& in, step_reply reply) {
  if (in.kind != input_kind::end && !reply.problem)
    ctx_.stats.step_duration(in.kind == input_kind::speech)
        .observe(std::chrono::duration<double>(std::chrono::steady_clock::now() - in.received).count());
  reply.last_seq = last_seq_;
  in.done(std::move(reply));
  ctx_.in_flight--;
}

void live_session::serve_reads() {
  if (busy_ || reads_.empty()) return;
  // Not busy: the engine holds exactly the last acknowledged step.
  if (!view_.world) view_.world = std::make_shared<const json>(api::world_json(*engine_));
  if (!view_.next_instruction) view_.next_instruction = std::make_shared<const json>(api::next_instruction_json(*engine_));
  auto reads = std::move(reads_);
  reads_.clear();
  const session_snapshot snap{std::make_shared<const json>(view_.full()), view_.next_instruction, last_seq_, ended_};
  for (auto& r : reads) r(snap);
}

void live_session::pump() {
  serve_reads();
  while (!busy_ && !queue_.empty()) {
    auto in = std::make_shared<input>(std::move(queue_.front()));
    queue_.pop_front();
    if (moved_) {
      finish_input(*in, {moved_problem(record_.id), {}});
      continue;
    }
    if (ended_) {
      finish_input(*in, {api::Problem{api::errc::session_ended, "session " + record_.id + " has ended"}, {}});
      continue;
    }
    busy_ = true;
    if (in->kind == input_kind::end) {
      // Ending needs no engine work: straight to the log.
      auto out = std::make_shared<outcome>();
      auto row = api::encode(*domain_, api::EndLogged{in->source});
      out->objects.push_back(api::event_json(0, 0, row.kind, row.payload));
      out->events.emplace_back(std::move(row.kind), std::move(row.payload));
      out->belief = view_;
      on_engine_done(in, out);
      return;
    }
    // Engine work on the pool; the outcome comes back to the strand.
    net::post(ctx_.workers, [self = shared_from_this(), in]() {
      auto out = std::make_shared<outcome>(self->run_engine(*in));
      net::post(self->strand_, [self, in, out]() { self->on_engine_done(in, out); });
    });
  }
}

void live_session::on_engine_done(std::shared_ptr<input> in, std::shared_ptr<outcome> out) {
  if (in->kind != input_kind::end) ctx_.stats.engine_duration(in->kind == input_kind::speech).observe(out->engine_seconds);
  if (out->failure) {
    ctx_.log.error("engine failure", {{"session_id", record_.id}, {"error", *out->failure}});
    finish_input(*in, {api::Problem{api::errc::internal, "the engine failed on this input"}, {}});
    rebuild_then_resume();
    return;
  }
  // Our lease is not fresh: another replica may be about to take the session over.
  if (!ctx_.lease_fresh()) return refuse_step(*in, lease_problem());
  storage::AppendRequest req;
  req.session_id = record_.id;
  if (!ctx_.replica_id.empty()) req.owner_id = ctx_.replica_id;
  const std::int64_t t = now_ms();
  const std::int64_t first = last_seq_ + 1;
  std::vector<std::shared_ptr<const std::string>> frames;
  std::int64_t seq = first;
  out->published = json::array();
  for (std::size_t i = 0; i < out->events.size(); ++i) {
    auto& [kind, payload] = out->events[i];
    // The event object (event_log.hpp): the stream frame, and the REST reply's events.
    json& ev = out->objects[i];
    ev["seq"] = seq;
    ev["time"] = t;
    frames.push_back(std::make_shared<const std::string>(ev.dump(-1, ' ', false, json::error_handler_t::replace)));
    if (in->source == "http") out->published.push_back(std::move(ev));
    storage::EventRecord e;
    e.seq = seq;
    e.time_ms = t;
    e.kind = kind;
    e.payload = std::move(payload);
    req.events.push_back(std::move(e));
    ++seq;
  }
  if (in->kind == input_kind::end) req.end_at_ms = t;
  auto self = shared_from_this();
  auto st = ctx_.store.append(std::move(req), [self, in, out, first, frames](const storage::Status& s) mutable {
    // Writer thread: hand the result back to the strand.
    net::post(self->strand_, [self, in, out, first, frames = std::move(frames), s]() mutable {
      self->on_durable(in, out, first, std::move(frames), s);
    });
  });
  if (!st.ok()) {
    refuse_step(*in, problem_of(st, "the event log"));
  }
}

void live_session::on_durable(std::shared_ptr<input> in, std::shared_ptr<outcome> out, std::int64_t first_seq,
                              std::vector<std::shared_ptr<const std::string>> frames, storage::Status status) {
  if (status == storage::errc::not_owner) {
    // Fenced: another replica took the session over. Nothing of this step is in the log.
    finish_input(*in, {moved_problem(record_.id), {}});
    relinquish_now(status.message());
    busy_ = false;
    pump();  // every queued input is refused the same way
    return;
  }
  if (!status.ok()) {
    ctx_.log.error("append failed", {{"session_id", record_.id}, {"status", status.to_string()}});
    return refuse_step(*in, problem_of(status, "the event log"));
  }
  last_seq_ = first_seq + static_cast<std::int64_t>(frames.size()) - 1;
  view_ = out->belief;
  broadcast(frames, first_seq);
  json body = out->reply.is_object() ? out->reply : json::object();
  body["session_id"] = record_.id;
  body["events"] = std::move(out->published);
  body["last_seq"] = last_seq_;
  if (in->kind == input_kind::end) {
    ended_ = true;
    body["status"] = "ended";
    for (auto& w : watchers_) w->finish(1000, "session ended");
    watchers_.clear();
    if (!moved_) ctx_.stats.sessions_open--;
    if (ctx_.on_ended) ctx_.on_ended(record_.id);
  } else if (in->source == "http") {
    if (!view_.world) view_.world = std::make_shared<const json>(api::world_json(*engine_));  // not busy: ours
    body["belief"] = view_.full();
  }
  busy_ = false;
  finish_input(*in, {std::nullopt, std::move(body)});
  pump();
}

void live_session::refuse_step(input& in, api::Problem problem) {
  finish_input(in, {std::move(problem), {}});
  if (in.kind == input_kind::end) {
    // Ending touched no engine state.
    busy_ = false;
    pump();
  } else {
    rebuild_then_resume();  // the engine ran ahead of the log: roll it back
  }
}

void live_session::rebuild_then_resume() {
  // busy_ stays set: the worker owns the engine until the replay is done.
  busy_ = true;
  net::post(ctx_.workers, [self = shared_from_this()]() {
    std::optional<std::string> err;
    try {
      err = self->replay(self->ctx_.store.all_events(self->record_.id));
    } catch (const std::exception& ex) {
      err = ex.what();
    }
    net::post(self->strand_, [self, err]() {
      if (err) {
        self->ctx_.log.error("rollback replay failed; the session is closed to input",
                             {{"session_id", self->record_.id}, {"error", *err}});
        self->ended_ = true;  // refuse further input rather than diverge from the log
      } else {
        self->view_ = self->engine_view_;
      }
      self->busy_ = false;
      self->pump();
    });
  });
}

void live_session::broadcast(const std::vector<std::shared_ptr<const std::string>>& frames, std::int64_t first_seq) {
  for (auto& w : watchers_)
    for (std::size_t i = 0; i < frames.size(); ++i) w->deliver(frames[i], first_seq + static_cast<std::int64_t>(i));
}

void live_session::snapshot(std::function<void(session_snapshot)> done) {
  net::dispatch(strand_, [self = shared_from_this(), done = std::move(done)]() mutable {
    self->reads_.push_back(std::move(done));
    self->serve_reads();  // now, or when the step in flight is done
  });
}

void live_session::attach(std::shared_ptr<watcher> w, std::optional<std::int64_t> after) {
  net::dispatch(strand_, [self = shared_from_this(), w = std::move(w), after]() {
    if (after && *after > self->last_seq_) {
      api::Problem p{api::errc::invalid_parameter,
                     "after=" + std::to_string(*after) + " is beyond the session's last seq " +
                         std::to_string(self->last_seq_),
                     "?after"};
      w->deliver(std::make_shared<const std::string>(api::ws_error_json(p, nullptr, self->last_seq_).dump()),
                 self->last_seq_);
    }
    self->attach_from(w, after ? *after : self->last_seq_);
  });
}

void live_session::attach_from(std::shared_ptr<watcher> w, std::int64_t from) {
  // Strand. Caught up: join the live stream (every later frame comes by broadcast).
  if (from >= last_seq_) {
    if (moved_) return w->finish(1012, "session moved to another replica");
    if (ended_) return w->finish(1000, "session ended");
    watchers_.push_back(w);
    w->caught_up();
    return;
  }
  // The durable frames after `from` come from the store, read on the blocking pool; what
  // is appended meanwhile is read by the next round, so nothing falls between the two.
  const std::int64_t until = last_seq_;
  net::post(ctx_.blocking, [self = shared_from_this(), w, from, until]() {
    std::vector<storage::EventRecord> page;
    bool failed = false;
    try {
      page = self->ctx_.store.history(self->record_.id, from, std::min(self->ctx_.limits.max_page, until - from));
    } catch (const std::exception& ex) {
      failed = true;
      self->ctx_.log.error("resume: history read failed", {{"session_id", self->record_.id}, {"error", ex.what()}});
    }
    net::post(self->strand_, [self, w, from, failed, page = std::move(page)]() {
      if (failed || page.empty()) return w->finish(1011, "the history could not be read; reconnect with after=" + std::to_string(from));
      std::int64_t last = from;
      for (const auto& e : page) {
        w->deliver(std::make_shared<const std::string>(api::event_text(e.seq, e.time_ms, e.kind, e.payload)), e.seq);
        last = e.seq;
      }
      self->attach_from(w, last);
    });
  });
}

void live_session::detach(const watcher* w) {
  net::dispatch(strand_, [self = shared_from_this(), w]() {
    std::erase_if(self->watchers_, [w](const std::shared_ptr<watcher>& x) { return x.get() == w; });
  });
}

void live_session::relinquish(std::string reason) {
  net::dispatch(strand_, [self = shared_from_this(), reason = std::move(reason)]() { self->relinquish_now(reason); });
}

void live_session::relinquish_now(const std::string& reason) {
  if (moved_) return;
  moved_ = true;
  ctx_.log.warn("session taken over by another replica; dropped here", {{"session_id", record_.id}, {"reason", reason}});
  for (auto& w : watchers_) w->finish(1012, "session moved to another replica");
  watchers_.clear();
  if (!ended_) ctx_.stats.sessions_open--;
  ctx_.stats.sessions_relinquished++;
  if (ctx_.on_lost) ctx_.on_lost(record_.id);
}

void live_session::close_watchers(std::uint16_t code, std::string reason) {
  net::dispatch(strand_, [self = shared_from_this(), code, reason = std::move(reason)]() {
    for (auto& x : self->watchers_) x->finish(code, reason);
    self->watchers_.clear();
  });
}

}  // namespace d4gr::server
