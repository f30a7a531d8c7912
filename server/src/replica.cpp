#include "replica.hpp"

#include <random>

namespace d4gr::server {

namespace {

std::string random_instance() {
  std::random_device rd;
  static constexpr char hex[] = "0123456789abcdef";
  std::string s;
  for (int i = 0; i < 16; ++i) s.push_back(hex[rd() % 16]);
  return s;
}

std::int64_t now_ms() {
  using namespace std::chrono;
  return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

}  // namespace

replica::replica(storage::Store& store, logger& log, std::string id, std::chrono::milliseconds lease)
    : store_(store), log_(log), id_(std::move(id)), instance_(random_instance()), lease_(lease) {}

replica::~replica() { stop(false); }

std::string replica::address() const { return address_; }

bool replica::may_write() const noexcept {
  const auto now = std::chrono::steady_clock::now().time_since_epoch();
  return std::chrono::duration_cast<std::chrono::nanoseconds>(now).count() < valid_until_ns_.load();
}

void replica::renewed_at(std::chrono::steady_clock::time_point sent) {
  const auto until = sent + lease_ - lease_ / 4;
  valid_until_ns_ = std::chrono::duration_cast<std::chrono::nanoseconds>(until.time_since_epoch()).count();
}

std::optional<std::string> replica::start(std::string address, reconcile_fn reconcile) {
  address_ = std::move(address);
  reconcile_ = std::move(reconcile);
  const auto sent = std::chrono::steady_clock::now();
  const auto st = store_.register_replica(id_, address_, instance_, lease_, now_ms());
  if (st == storage::errc::invalid_argument) return "cannot register replica " + id_ + ": " + st.to_string();
  if (st.ok()) {
    renewed_at(sent);
    log_.info("replica registered", {{"replica_id", id_}, {"address", address_}, {"lease_ms", lease_.count()}});
  } else {
    // A database that cannot be written now (read-only, full, unreachable): serve reads,
    // write nothing, and register as soon as the heartbeat can.
    registered_ = false;
    log_.error("cannot register this replica now; it writes nothing until it can",
               {{"replica_id", id_}, {"status", st.to_string()}});
  }
  thread_ = std::thread([this] { beat(); });
  return std::nullopt;
}

void replica::beat() {
  const auto period = lease_ / 4;
  int beats = 0;
  bool lost = false;
  std::unique_lock lock(mutex_);
  while (!stopping_) {
    wake_.wait_for(lock, period, [this] { return stopping_; });
    if (stopping_) break;
    lock.unlock();
    const auto sent = std::chrono::steady_clock::now();
    storage::Status st;
    try {
      st = registered_ ? store_.renew_replica(id_, instance_, lease_) : storage::Status{storage::errc::not_found};
      if (st == storage::errc::not_found) {  // not yet, retired by hand, or the table was restored
        st = store_.register_replica(id_, address_, instance_, lease_, now_ms());
        if (st.ok() && !registered_) {
          registered_ = true;
          lost = true;  // reconcile at once: what we own is what the database says
          log_.info("replica registered", {{"replica_id", id_}, {"address", address_}, {"lease_ms", lease_.count()}});
        }
      }
    } catch (const std::exception& ex) {
      st = storage::Status{storage::errc::unavailable, ex.what()};
    }
    if (st.ok()) {
      renewed_at(sent);
      if (lost) log_.info("replica lease renewed again", {{"replica_id", id_}});
      if (lost || ++beats % 4 == 0) {
        try {
          if (reconcile_) reconcile_(false);
        } catch (const std::exception& ex) {
          log_.warn("cannot list the sessions this replica owns", {{"error", ex.what()}});
        }
      }
      lost = false;
    } else if (st == storage::errc::not_owner) {
      // A newer process runs with our id: it owns what we owned. Never write again.
      valid_until_ns_ = 0;
      log_.error("another process registered this replica id; this one stops writing",
                 {{"replica_id", id_}, {"status", st.to_string()}});
      if (reconcile_) reconcile_(true);
      lock.lock();
      superseded_ = true;
      break;
    } else {
      if (!may_write() && !lost) {
        lost = true;
        log_.error("replica lease lapsed: writes stop until it is renewed", {{"replica_id", id_}, {"status", st.to_string()}});
      } else {
        log_.warn("replica lease renewal failed", {{"replica_id", id_}, {"status", st.to_string()}});
      }
    }
    lock.lock();
  }
}

void replica::stop(bool retire) {
  {
    std::lock_guard lock(mutex_);
    if (stopping_ && !thread_.joinable()) return;
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
  if (!retire || superseded_ || !registered_) return;
  valid_until_ns_ = 0;
  if (auto st = store_.retire_replica(id_, instance_); !st.ok())
    log_.warn("cannot release this replica's sessions (they are taken over when its lease runs out)",
              {{"replica_id", id_}, {"status", st.to_string()}});
  else
    log_.info("replica retired: its sessions are free to claim", {{"replica_id", id_}});
}

}  // namespace d4gr::server
