// This process as one replica among those that share the database: its registration,
// the ownership lease it renews by heartbeat, and the deadline after which it must not
// write. The ownership rules themselves are the store's (store.hpp, "Replicas and
// ownership"); this service keeps the lease alive and says when it may not be trusted.
//
// Why a local deadline as well as the database's lease: the lease is judged on the
// database's clock by the replica that wants to take over. This replica cannot read that
// clock, so it counts from the moment it SENT its last successful renewal, on its own
// steady clock, and stops a margin (lease / 4) before the lease can have run out. A
// takeover is then never concurrent with a write of ours that we believe is allowed; the
// append fence (the owner check under the row lock) catches the rest.
//
// Threads: one heartbeat thread; may_write() and the accessors are thread-safe.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "d4gr/storage/store.hpp"
#include "logger.hpp"

namespace d4gr::server {

class replica {
 public:
  // Called on the heartbeat thread every few beats and at once after the lease was lost
  // and won back: the sessions held in memory that the database gives to another
  // replica were taken over and must be dropped (session_manager::reconcile). With
  // `superseded`, another process registered our id: drop every session.
  using reconcile_fn = std::function<void(bool superseded)>;

  replica(storage::Store& store, logger& log, std::string id, std::chrono::milliseconds lease);
  ~replica();  // stop(false)
  replica(const replica&) = delete;
  replica& operator=(const replica&) = delete;

  // Registers under `address` and starts the heartbeat. An error message when the
  // store refuses the registration (then nothing runs).
  std::optional<std::string> start(std::string address, reconcile_fn reconcile);
  // Stops the heartbeat. With `retire`, releases every session we own so another replica
  // can claim them at once (a clean stop, after the sessions drained).
  void stop(bool retire);

  const std::string& id() const noexcept { return id_; }
  const std::string& instance() const noexcept { return instance_; }
  std::string address() const;
  std::chrono::milliseconds lease() const noexcept { return lease_; }
  // True while the last successful renewal is recent enough (see above).
  bool may_write() const noexcept;

 private:
  void beat();  // heartbeat thread
  void renewed_at(std::chrono::steady_clock::time_point sent);

  storage::Store& store_;
  logger& log_;
  const std::string id_;
  const std::string instance_;
  const std::chrono::milliseconds lease_;
  std::string address_;
  reconcile_fn reconcile_;
  std::atomic<std::int64_t> valid_until_ns_{0};  // steady clock
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stopping_ = false;
  bool superseded_ = false;
  bool registered_ = true;   // heartbeat thread (after start)  // another process registered our id: we never write again
  std::thread thread_;
};

}  // namespace d4gr::server
