// The open sessions of this server, by id. The map is the only shared
// registry: lookups copy a shared_ptr out under the lock and act outside it.
// Creating a session writes its row synchronously (call it from a worker,
// never from an I/O thread); the per-user limit is checked under the same
// lock as the insert, so two racing creates cannot both pass it.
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
  std::vector<std::shared_ptr<live_session>> all() const;
  std::size_t size() const;

  // Blocking (SQLite write). The new record, or the problem.
  api::Result<storage::SessionRecord> create(const api::CreateSession& request, const std::string& user_id);

 private:
  void forget(const std::string& id);

  net::io_context& ioc_;
  session_context& ctx_;
  domain_registry& domains_;
  mutable std::mutex mutex_;
  std::mutex create_mutex_;  // serialises the per-user limit check with the insert
  std::set<std::string> stored_documents_;  // domain documents known to be in the store (under create_mutex_)
  std::map<std::string, std::shared_ptr<live_session>> sessions_;
};

}  // namespace d4gr::server
