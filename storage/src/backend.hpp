// What each storage backend (SQLite, PostgreSQL) implements behind Store.
//
// Private to the storage room. Store (store.cpp) validates every argument that does not
// need the database (ids, hashes, token user counts, a document's SHA-256) and clamps
// limits, so a backend receives only well-formed input and implements the SQL. The
// semantics are Store's, documented in store.hpp; both backends share the Writer
// (writer.hpp) for group commit, health and the probe.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "d4gr/storage/store.hpp"

namespace d4gr::storage::detail {

class Backend {
 public:
  virtual ~Backend() = default;

  virtual Status create_session(const SessionRecord& session) = 0;
  virtual Status end_session(const std::string& id, std::int64_t ended_at_ms) = 0;
  virtual std::optional<SessionRecord> get_session(const std::string& id) = 0;
  // `limit` is already clamped, `offset` >= 0, and `user_ids` not an empty set.
  virtual std::vector<SessionRecord> list_sessions(const SessionFilter& filter) = 0;
  virtual std::int64_t count_open_sessions_for_user(const std::string& user_id) = 0;
  virtual std::vector<SessionRecord> open_sessions() = 0;

  virtual Writer& writer() = 0;
  // `limit` already clamped.
  virtual std::vector<EventRecord> history(const std::string& session_id, std::int64_t after_seq,
                                           std::int64_t limit) = 0;
  virtual std::vector<EventRecord> all_events(const std::string& session_id) = 0;

  // `users` is the token's distinct users, already checked against its scope.
  virtual Status create_token(const TokenRecord& token, const std::set<std::string>& users) = 0;
  virtual std::optional<TokenRecord> find_token_by_hash(const std::string& hash) = 0;
  virtual std::vector<TokenRecord> list_tokens() = 0;
  virtual Status revoke_token(const std::string& id, std::int64_t revoked_at_ms) = 0;

  virtual Status put_domain_document(const std::string& name, const std::string& sha256,
                                     const std::string& document, std::int64_t created_at_ms) = 0;
  virtual std::optional<std::string> get_domain_document(const std::string& sha256) = 0;

  // Replicas and ownership: arguments already checked (non-empty ids, lease > 0 ms).
  virtual Status register_replica(const ReplicaRecord& replica, std::int64_t lease_ms) = 0;
  virtual Status renew_replica(const std::string& id, const std::string& instance,
                               std::int64_t lease_ms) = 0;
  virtual Status retire_replica(const std::string& id, const std::string& instance) = 0;
  virtual std::vector<ReplicaRecord> replicas() = 0;
  virtual std::optional<SessionOwner> session_owner(const std::string& id) = 0;
  virtual Status claim_session(const std::string& id, const std::string& replica_id) = 0;
  virtual std::vector<std::string> owned_sessions(const std::string& replica_id) = 0;

  virtual Status backup_to(const std::string& path) = 0;
  virtual Status checkpoint() = 0;
  virtual StoreInfo info() = 0;
  // Drains and joins the writer (and any helper thread) before anything is destroyed.
  virtual void stop() = 0;
};

std::unique_ptr<Backend> open_sqlite(const std::string& path, const StoreOptions& options);
std::unique_ptr<Backend> open_postgres(const std::string& url, const StoreOptions& options);

// Shared by both backends: the first of the session columns, in this order.
inline constexpr const char* session_columns =
    "id, user_id, domain, policy, seed, sensor_reliability, status, created_at_ms, ended_at_ms, "
    "last_seq, config, domain_sha256, owner_id";

}  // namespace d4gr::storage::detail
