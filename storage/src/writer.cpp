#include "d4gr/storage/writer.hpp"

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

Writer::Writer(std::unique_ptr<WriteConnection> connection, WriterOptions options,
               std::optional<std::string> unwritable_reason)
    : options_(options), connection_(std::move(connection)) {
  options_.queue_capacity = std::max<std::size_t>(options_.queue_capacity, 1);
  options_.max_batch = std::max<std::size_t>(options_.max_batch, 1);
  options_.probe_interval = std::max(options_.probe_interval, std::chrono::milliseconds(1));
  stats_.queue_capacity = options_.queue_capacity;
  health_.since = std::chrono::steady_clock::now();
  if (unwritable_reason) {
    health_.writable = false;
    health_.reason = std::move(*unwritable_reason);
    health_.transitions = 1;
    next_probe_ = health_.since + options_.probe_interval;
  }
  thread_ = std::thread([this] { run(); });
  thread_id_ = thread_.get_id();
}

Writer::~Writer() { stop(); }

Status Writer::append(AppendRequest request, AppendCallback on_done) {
  if (Status shape = check_request_shape(request); !shape.ok()) return shape;
  {
    std::lock_guard lock(queue_mutex_);
    if (stopping_) return {errc::stopped, "the store is stopping"};
    if (!health_.writable) {
      ++stats_.rejected_unavailable;
      return {errc::unavailable, "the store cannot write now: " + health_.reason};
    }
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

StoreHealth Writer::health() const {
  std::lock_guard lock(queue_mutex_);
  return health_;
}

Status Writer::refuse_if_unwritable() const {
  std::lock_guard lock(queue_mutex_);
  if (health_.writable) return {};
  return {errc::unavailable, "the store cannot write now: " + health_.reason};
}

void Writer::mark_unwritable(const std::string& reason) {
  {
    std::lock_guard lock(queue_mutex_);
    if (!health_.writable) return;  // keep the first reason and its time
    health_.writable = false;
    health_.reason = reason;
    health_.last_probe_error.clear();
    health_.since = std::chrono::steady_clock::now();
    health_.probes = 0;
    ++health_.transitions;
    next_probe_ = health_.since + options_.probe_interval;
  }
  queue_cv_.notify_all();  // the writer thread switches to waiting for the next probe
}

void Writer::run() {
  std::vector<Pending> group;
  for (;;) {
    bool probe_now = false;
    {
      std::unique_lock lock(queue_mutex_);
      if (health_.writable) {
        queue_cv_.wait(lock, [this] { return stopping_ || !queue_.empty() || !health_.writable; });
      } else {
        queue_cv_.wait_until(lock, next_probe_, [this] {
          return stopping_ || !queue_.empty() || health_.writable;
        });
      }
      if (queue_.empty() && stopping_) return;  // everything accepted is done
      const std::size_t take = std::min(queue_.size(), options_.max_batch);
      group.reserve(take);
      std::move(queue_.begin(), queue_.begin() + static_cast<std::ptrdiff_t>(take),
                std::back_inserter(group));
      queue_.erase(queue_.begin(), queue_.begin() + static_cast<std::ptrdiff_t>(take));
      probe_now = group.empty() && !health_.writable &&
                  std::chrono::steady_clock::now() >= next_probe_;
    }
    if (!group.empty()) {
      commit_group(group);
      for (const Pending& pending : group) invoke(pending.on_done, pending.status);
      group.clear();
    } else if (probe_now) {
      probe();
    }
  }
}

void Writer::probe() {
  std::optional<std::string> error;
  {
    std::lock_guard lock(db_mutex_);
    try {
      connection_->settle();
      connection_->probe();
    } catch (const StorageError& failure) {
      error = failure.to_write_status().to_string();
    }
    connection_->settle();
  }
  {
    std::lock_guard lock(queue_mutex_);
    ++health_.probes;
    if (error) {
      health_.last_probe_error = *error;
      next_probe_ = std::chrono::steady_clock::now() + options_.probe_interval;
      return;
    }
    health_.writable = true;
    health_.reason.clear();
    health_.last_probe_error.clear();
    health_.since = std::chrono::steady_clock::now();
  }
}

void Writer::commit_group(std::vector<Pending>& group) {
  using clock = std::chrono::steady_clock;  // measures latency only; never stored
  std::uint64_t transactions = 0;
  std::uint64_t failed_transactions = 0;
  LatencyHistogram latencies;
  std::optional<std::string> unavailable;  // why the disk refused, if it did

  // One transaction around `requests`; fills in their statuses. Throws StorageError
  // when BEGIN/COMMIT fails or the database abandoned the transaction (settle() then
  // rolls back whatever is left open).
  auto attempt = [&](Pending* first, Pending* last) {
    const auto start = clock::now();
    connection_->begin();
    for (Pending* p = first; p != last; ++p) p->status = connection_->apply_in_savepoint(p->request);
    connection_->commit();
    latencies.observe(std::chrono::duration<double, std::milli>(clock::now() - start).count());
    ++transactions;
  };
  // Every request of a failed transaction fails: none is ok unless its COMMIT was.
  auto fail_all = [&](Pending* first, Pending* last, const Status& status) {
    for (Pending* p = first; p != last; ++p) p->status = status;
  };

  {
    std::lock_guard lock(db_mutex_);
    Pending* const begin = group.data();
    Pending* const end = group.data() + group.size();
    if (Status refused = refuse_if_unwritable(); !refused.ok()) {
      // Queued before the store turned unwritable: fail fast, leave the disk alone.
      fail_all(begin, end, refused);
    } else {
      connection_->settle();
      try {
        attempt(begin, end);
      } catch (const StorageError& group_error) {
        ++failed_transactions;
        connection_->settle();
        const Status status = group_error.to_write_status();
        if (group.size() == 1 || status == errc::unavailable) {
          // A full or read-only disk fails the single retries too; don't hammer it.
          fail_all(begin, end, status);
        } else {
          // The group was rolled back as a whole; retry each request on its own so only
          // the ones that really cannot be written fail.
          for (Pending* p = begin; p != end; ++p) {
            try {
              attempt(p, p + 1);
            } catch (const StorageError& error) {
              ++failed_transactions;
              connection_->settle();
              p->status = error.to_write_status();
              if (p->status == errc::unavailable) {
                fail_all(p + 1, end, p->status);
                break;
              }
            }
          }
        }
      }
      for (const Pending& pending : group) {
        if (pending.status == errc::unavailable) {
          unavailable = pending.status.to_string();
          break;
        }
      }
    }
  }
  if (unavailable) mark_unwritable(*unavailable);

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

}  // namespace d4gr::storage
