// Store: the checks both backends share, then the backend the location names.
#include "d4gr/storage/store.hpp"

#include <algorithm>
#include <set>
#include <utility>

#include "backend.hpp"
#include "d4gr/storage/postgres.hpp"
#include "d4gr/storage/sha256.hpp"

namespace d4gr::storage {

namespace {

bool is_sha256_hex(const std::string& hash) {
  return hash.size() == 64 && std::all_of(hash.begin(), hash.end(), [](char c) {
           return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
         });
}

}  // namespace

struct Store::Impl {
  std::unique_ptr<detail::Backend> backend;
  StoreOptions options;

  std::int64_t clamp_limit(std::int64_t limit) const {
    return std::clamp<std::int64_t>(limit, 0, std::max<std::int64_t>(options.max_page, 0));
  }
};

Store Store::open(const std::string& location, StoreOptions options) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->backend = is_postgres_url(location) ? detail::open_postgres(location, options)
                                            : detail::open_sqlite(location, options);
  return Store(std::move(impl));
}

Store::Store(std::unique_ptr<Impl> impl) noexcept : impl_(std::move(impl)) {}
Store::Store(Store&& other) noexcept = default;
Store& Store::operator=(Store&& other) noexcept = default;
Store::~Store() {
  if (impl_) impl_->backend->stop();  // drain the writer before any member goes
}

// ---- sessions -------------------------------------------------------------------

Status Store::create_session(const SessionRecord& session) {
  if (session.id.empty()) return {errc::invalid_argument, "session id is empty"};
  if (session.user_id.empty()) return {errc::invalid_argument, "session user_id is empty"};
  if (session.status != SessionStatus::open || session.ended_at_ms || session.last_seq != 0) {
    return {errc::invalid_argument,
            "a new session must be open, with last_seq 0 and no ended_at_ms"};
  }
  if (session.domain_sha256 && !is_sha256_hex(*session.domain_sha256)) {
    return {errc::invalid_argument, "domain_sha256 must be 64 lower-case hex characters"};
  }
  return impl_->backend->create_session(session);
}

Status Store::end_session(const std::string& id, std::int64_t ended_at_ms) {
  return impl_->backend->end_session(id, ended_at_ms);
}

std::optional<SessionRecord> Store::get_session(const std::string& id) const {
  return impl_->backend->get_session(id);
}

std::vector<SessionRecord> Store::list_sessions(const SessionFilter& filter) const {
  if (filter.user_ids && filter.user_ids->empty()) return {};
  SessionFilter clamped = filter;
  clamped.limit = impl_->clamp_limit(filter.limit);
  clamped.offset = std::max<std::int64_t>(filter.offset, 0);
  return impl_->backend->list_sessions(clamped);
}

std::int64_t Store::count_open_sessions_for_user(const std::string& user_id) const {
  return impl_->backend->count_open_sessions_for_user(user_id);
}

std::vector<SessionRecord> Store::open_sessions() const { return impl_->backend->open_sessions(); }

// ---- the dialogue history ---------------------------------------------------------

Status Store::append(AppendRequest request, AppendCallback on_durable) {
  return impl_->backend->writer().append(std::move(request), std::move(on_durable));
}

Status Store::append_sync(AppendRequest request) {
  return impl_->backend->writer().append_sync(std::move(request));
}

std::vector<EventRecord> Store::history(const std::string& session_id, std::int64_t after_seq,
                                        std::int64_t limit) const {
  return impl_->backend->history(session_id, after_seq, impl_->clamp_limit(limit));
}

std::vector<EventRecord> Store::all_events(const std::string& session_id) const {
  return impl_->backend->all_events(session_id);
}

// ---- tokens -----------------------------------------------------------------------

Status Store::create_token(const TokenRecord& token) {
  if (token.id.empty()) return {errc::invalid_argument, "token id is empty"};
  if (!is_sha256_hex(token.hash)) {
    return {errc::invalid_argument, "token hash must be 64 lower-case hex characters (SHA-256)"};
  }
  const std::set<std::string> users(token.user_ids.begin(), token.user_ids.end());
  if (users.count(std::string()) != 0) return {errc::invalid_argument, "empty user id"};
  switch (token.scope) {
    case TokenScope::admin:
      if (!users.empty()) return {errc::invalid_argument, "an admin token has no users"};
      break;
    case TokenScope::device:
      if (users.size() != 1) {
        return {errc::invalid_argument, "a device token has exactly one user, got " +
                                            std::to_string(users.size())};
      }
      break;
    case TokenScope::caregiver:
      break;
  }
  return impl_->backend->create_token(token, users);
}

std::optional<TokenRecord> Store::find_token_by_hash(const std::string& hash) const {
  return impl_->backend->find_token_by_hash(hash);
}

std::vector<TokenRecord> Store::list_tokens() const { return impl_->backend->list_tokens(); }

Status Store::revoke_token(const std::string& id, std::int64_t revoked_at_ms) {
  return impl_->backend->revoke_token(id, revoked_at_ms);
}

// ---- domain documents ---------------------------------------------------------------

Status Store::put_domain_document(const std::string& name, const std::string& sha256,
                                  const std::string& document, std::int64_t created_at_ms) {
  if (name.empty()) return {errc::invalid_argument, "domain name is empty"};
  if (!is_sha256_hex(sha256)) {
    return {errc::invalid_argument, "domain sha256 must be 64 lower-case hex characters"};
  }
  // Content addressing is only worth something if the address is the content's.
  if (const std::string actual = sha256_hex(document); actual != sha256) {
    return {errc::invalid_argument,
            "domain sha256 " + sha256 + " is not the SHA-256 of the document (" + actual + ")"};
  }
  return impl_->backend->put_domain_document(name, sha256, document, created_at_ms);
}

std::optional<std::string> Store::get_domain_document(const std::string& sha256) const {
  return impl_->backend->get_domain_document(sha256);
}

// ---- replicas and ownership ----------------------------------------------------------

Status Store::register_replica(const std::string& id, const std::string& address,
                               const std::string& instance, std::chrono::milliseconds lease,
                               std::int64_t started_at_ms) {
  if (id.empty()) return {errc::invalid_argument, "replica id is empty"};
  if (instance.empty()) return {errc::invalid_argument, "replica instance is empty"};
  if (lease.count() <= 0) return {errc::invalid_argument, "a lease must be longer than 0 ms"};
  ReplicaRecord r;
  r.id = id;
  r.address = address;
  r.instance = instance;
  r.started_at_ms = started_at_ms;
  return impl_->backend->register_replica(r, lease.count());
}

Status Store::renew_replica(const std::string& id, const std::string& instance,
                            std::chrono::milliseconds lease) {
  if (id.empty() || instance.empty()) return {errc::invalid_argument, "replica id or instance is empty"};
  if (lease.count() <= 0) return {errc::invalid_argument, "a lease must be longer than 0 ms"};
  return impl_->backend->renew_replica(id, instance, lease.count());
}

Status Store::retire_replica(const std::string& id, const std::string& instance) {
  if (id.empty() || instance.empty()) return {errc::invalid_argument, "replica id or instance is empty"};
  return impl_->backend->retire_replica(id, instance);
}

std::vector<ReplicaRecord> Store::replicas() const { return impl_->backend->replicas(); }

std::optional<SessionOwner> Store::session_owner(const std::string& id) const {
  return impl_->backend->session_owner(id);
}

Status Store::claim_session(const std::string& id, const std::string& replica_id) {
  if (id.empty() || replica_id.empty()) return {errc::invalid_argument, "session or replica id is empty"};
  return impl_->backend->claim_session(id, replica_id);
}

std::vector<std::string> Store::owned_sessions(const std::string& replica_id) const {
  return impl_->backend->owned_sessions(replica_id);
}

// ---- operations -------------------------------------------------------------------

Status Store::backup_to(const std::string& path) const { return impl_->backend->backup_to(path); }

Status Store::checkpoint() { return impl_->backend->checkpoint(); }

WriterStats Store::writer_stats() const { return impl_->backend->writer().stats(); }

StoreHealth Store::health() const { return impl_->backend->writer().health(); }

StoreInfo Store::info() const { return impl_->backend->info(); }

void Store::stop() { impl_->backend->stop(); }

}  // namespace d4gr::storage
