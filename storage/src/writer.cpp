#include "d4gr/storage/writer.hpp"

#include <sqlite3.h>

#include <algorithm>
#include <future>
#include <iterator>
#include <memory>
#include <utility>

namespace d4gr::storage {

void LatencyHistogram::observe(double ms) noexcept {
  for (std::size_t i = 0; i < bounds_ms.size(); ++i) {
    if (ms <= bounds_ms[i]) ++cumulative[i];
  }
  ++cumulative.back();
  ++count;
  sum_ms += ms;
}

namespace {

// Sequence numbers inside one request must be consecutive and start at >= 1; the link
// to the session's last_seq is checked by the writer, against the database.
Status check_request_shape(const AppendRequest& request) {
  if (request.session_id.empty()) return {errc::invalid_argument, "session_id is empty"};
  if (request.events.empty() && !request.end_at_ms) {
    return {errc::invalid_argument, "request has no events and does not end the session"};
  }
  for (std::size_t i = 0; i < request.events.size(); ++i) {
    const EventRecord& event = request.events[i];
    if (event.kind.empty()) {
      return {errc::invalid_argument, "event seq " + std::to_string(event.seq) + " has no kind"};
    }
    if (i == 0 && event.seq < 1) {
      return {errc::bad_sequence, "seq must be >= 1, got " + std::to_string(event.seq)};
    }
    if (i > 0 && event.seq != request.events[i - 1].seq + 1) {
      return {errc::bad_sequence, "seq not consecutive in request: " +
                                      std::to_string(request.events[i - 1].seq) + " then " +
                                      std::to_string(event.seq)};
    }
  }
  return {};
}

void invoke(const AppendCallback& callback, const Status& status) noexcept {
  if (!callback) return;
  try {
    callback(status);
  } catch (...) {
    // Exceptions never cross a completion handler; the writer thread must survive.
  }
}

}  // namespace

Writer::Writer(Database db, WriterOptions options)
    : options_(options), db_(std::move(db)) {
  options_.queue_capacity = std::max<std::size_t>(options_.queue_capacity, 1);
  options_.max_batch = std::max<std::size_t>(options_.max_batch, 1);
  stats_.queue_capacity = options_.queue_capacity;
  thread_ = std::thread([this] { run(); });
  thread_id_ = thread_.get_id();
}

Writer::~Writer() { stop(); }

Status Writer::append(AppendRequest request, AppendCallback on_done) {
  if (Status shape = check_request_shape(request); !shape.ok()) return shape;
  {
    std::lock_guard lock(queue_mutex_);
    if (stopping_) return {errc::stopped, "the store is stopping"};
    if (queue_.size() >= options_.queue_capacity) {
      ++stats_.rejected_busy;
      return {errc::busy, "write queue full (" + std::to_string(options_.queue_capacity) +
                              " requests waiting)"};
    }
    queue_.push_back(Pending{std::move(request), std::move(on_done), {}});
  }
  queue_cv_.notify_one();
  return {};
}

Status Writer::append_sync(AppendRequest request) {
  if (std::this_thread::get_id() == thread_id_) {
    return {errc::invalid_argument, "append_sync called from a writer callback would deadlock"};
  }
  // The callback co-owns the promise: set_value may still be running on the writer
  // thread when get() below returns.
  auto done = std::make_shared<std::promise<Status>>();
  std::future<Status> result = done->get_future();
  Status accepted = append(std::move(request),
                           [done](const Status& status) { done->set_value(status); });
  if (!accepted.ok()) return accepted;
  return result.get();
}

void Writer::stop() {
  {
    std::lock_guard lock(queue_mutex_);
    stopping_ = true;
  }
  queue_cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

WriterStats Writer::stats() const {
  std::lock_guard lock(queue_mutex_);
  WriterStats copy = stats_;
  copy.queue_depth = queue_.size();
  return copy;
}

void Writer::run() {
  std::vector<Pending> group;
  for (;;) {
    {
      std::unique_lock lock(queue_mutex_);
      queue_cv_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping, and everything accepted is done
      const std::size_t take = std::min(queue_.size(), options_.max_batch);
      group.reserve(take);
      std::move(queue_.begin(), queue_.begin() + static_cast<std::ptrdiff_t>(take),
                std::back_inserter(group));
      queue_.erase(queue_.begin(), queue_.begin() + static_cast<std::ptrdiff_t>(take));
    }
    commit_group(group);
    for (const Pending& pending : group) invoke(pending.on_done, pending.status);
    group.clear();
  }
}

void Writer::commit_group(std::vector<Pending>& group) {
  using clock = std::chrono::steady_clock;  // measures latency only; never stored
  std::uint64_t transactions = 0;
  std::uint64_t failed_transactions = 0;
  LatencyHistogram latencies;

  // One transaction around `requests`; fills in their statuses. Throws StorageError
  // when BEGIN/COMMIT fails or SQLite abandoned the transaction.
  auto attempt = [&](Pending* first, Pending* last) {
    const auto start = clock::now();
    Transaction tx(db_, Transaction::Mode::immediate);
    for (Pending* p = first; p != last; ++p) p->status = apply_in_savepoint(p->request);
    tx.commit();
    latencies.observe(std::chrono::duration<double, std::milli>(clock::now() - start).count());
    ++transactions;
  };

  {
    std::lock_guard lock(db_mutex_);
    try {
      attempt(group.data(), group.data() + group.size());
    } catch (const StorageError& group_error) {
      ++failed_transactions;
      if (group.size() == 1) {
        group.front().status = group_error.to_status();
      } else {
        // The group was rolled back as a whole; retry each request on its own so only
        // the ones that really cannot be written fail.
        for (Pending& pending : group) {
          try {
            attempt(&pending, &pending + 1);
          } catch (const StorageError& error) {
            ++failed_transactions;
            pending.status = error.to_status();
          }
        }
      }
    }
  }

  std::lock_guard lock(queue_mutex_);
  stats_.transactions += transactions;
  stats_.failed_transactions += failed_transactions;
  for (std::size_t i = 0; i < latencies.cumulative.size(); ++i) {
    stats_.commit_latency.cumulative[i] += latencies.cumulative[i];
  }
  stats_.commit_latency.count += latencies.count;
  stats_.commit_latency.sum_ms += latencies.sum_ms;
  for (const Pending& pending : group) {
    if (pending.status.ok()) {
      ++stats_.requests_committed;
      stats_.events_committed += pending.request.events.size();
    } else {
      ++stats_.requests_failed;
    }
  }
}

Status Writer::apply_in_savepoint(const AppendRequest& request) {
  try {
    Savepoint savepoint(db_, "append_request");
    Status status = apply(request);
    if (status.ok()) {
      savepoint.release();
    } else {
      savepoint.rollback();
    }
    return status;
  } catch (const StorageError& error) {
    // SQLite may abandon the whole transaction after some errors (I/O, out of memory);
    // then the group cannot go on and must be retried request by request.
    if (!db_.in_transaction()) throw;
    return error.to_status();
  }
}

Status Writer::apply(const AppendRequest& request) {
  std::int64_t last_seq = 0;
  {
    auto session = db_.cached("SELECT status, last_seq FROM sessions WHERE id = ?1");
    session->bind_text(1, request.session_id);
    if (!session->step()) {
      return {errc::not_found, "unknown session '" + request.session_id + "'"};
    }
    if (session->column_text(0) != "open") {
      return {errc::session_ended, "session '" + request.session_id + "' is ended"};
    }
    last_seq = session->column_int64(1);
  }
  if (!request.events.empty() && request.events.front().seq != last_seq + 1) {
    return {errc::bad_sequence, "session '" + request.session_id + "': expected seq " +
                                    std::to_string(last_seq + 1) + ", got " +
                                    std::to_string(request.events.front().seq)};
  }
  for (const EventRecord& event : request.events) {
    auto insert = db_.cached(
        "INSERT INTO events (session_id, seq, time_ms, kind, payload) VALUES (?1, ?2, ?3, ?4, ?5)");
    insert->bind_text(1, request.session_id)
        .bind_int64(2, event.seq)
        .bind_int64(3, event.time_ms)
        .bind_text(4, event.kind)
        .bind_text(5, event.payload);
    insert->run();
  }
  const std::int64_t new_last = request.events.empty() ? last_seq : request.events.back().seq;
  if (request.end_at_ms) {
    auto update = db_.cached(
        "UPDATE sessions SET last_seq = ?2, status = 'ended', ended_at_ms = ?3 WHERE id = ?1");
    update->bind_text(1, request.session_id).bind_int64(2, new_last).bind_int64(3, *request.end_at_ms);
    update->run();
  } else {
    auto update = db_.cached("UPDATE sessions SET last_seq = ?2 WHERE id = ?1");
    update->bind_text(1, request.session_id).bind_int64(2, new_last);
    update->run();
  }
  return {};
}

}  // namespace d4gr::storage
