// The open sessions this replica owns, by id. The map is the only shared
// registry: lookups copy a shared_ptr out under the lock and act outside it.
// Creating a session writes its row synchronously (call it from a worker,
// never from an I/O thread); the per-user limit is checked under the same
// lock as the insert, so two racing creates cannot both pass it.
//
// Replicas (store.hpp, "Replicas and ownership"). A session created here is
// owned here. locate() is how a request finds its session: in memory; else, when
// a live replica owns it, that replica's address (the caller redirects, 307);
// else it claims the session — nobody owns it, or its owner's lease ran out —
// and restores it by replaying the log (a takeover). Both are blocking store
// calls: call locate() from the blocking pool, never an I/O thread or a strand.
#pragma once

#include <cstddef>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "d4gr/api/messages.hpp"
#include "d4gr/storage/store.hpp"
#include "domain_registry.hpp"
#include "live_session.hpp"
#include "net.hpp"

namespace d4gr::server {

class session_manager {
 public:
  session_manager(net::io_context& ioc, session_context& ctx, domain_registry& domains);

  // Restores every open session from the log (blocking, on `threads`
  // threads). Returns the number restored; failures are logged and skipped.
  std::size_t restore_all(int threads);

  std::shared_ptr<live_session> find(const std::string& id) const;

  // Where the open session `rec` is served. Exactly one of `live` / `owner_address` is
  // set, or the problem (session_ended, storage faults, a replica that may not write).
  struct location {
    std::shared_ptr<live_session> live;  // here
    std::string owner_address;           // elsewhere: the live owner's base URL
    std::string owner_id;
  };
  api::Result<location> locate(const storage::SessionRecord& rec);

  // For the heartbeat (replica::reconcile_fn): sessions held here that the database
  // gives to another replica are relinquished; with `all`, every session. Blocking.
  void reconcile(bool all);
  std::vector<std::shared_ptr<live_session>> all() const;
  std::size_t size() const;

  // Blocking (SQLite write). The new record, or the problem.
  api::Result<storage::SessionRecord> create(const api::CreateSession& request, const std::string& user_id);

 private:
  void forget(const std::string& id);
  // Holds `s` here from now on (the map and the open-sessions gauge).
  void adopt(const std::shared_ptr<live_session>& s);
  // Builds the live session of `rec` from its log. The error, or the session.
  api::Result<std::shared_ptr<live_session>> load(const storage::SessionRecord& rec);

  net::io_context& ioc_;
  session_context& ctx_;
  domain_registry& domains_;
  mutable std::mutex mutex_;
  std::mutex create_mutex_;  // serialises the per-user limit check with the insert
  std::mutex claim_mutex_;   // one takeover at a time: a session is never restored twice
  std::set<std::string> stored_documents_;  // domain documents known to be in the store (under create_mutex_)
  std::map<std::string, std::shared_ptr<live_session>> sessions_;
};

}  // namespace d4gr::server
