// d4gr/storage/records.hpp — the rows the storage room keeps, as plain value types.
//
// Payload and config strings are opaque to storage: JSON text written by the server.
// Times are milliseconds since the Unix epoch and always come from the caller; the
// storage room has no clock of its own.
#pragma once

#include <cstdint>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

namespace d4gr::storage {

enum class SessionStatus { open, ended };

// "open" / "ended", as stored in sessions.status.
std::string_view to_string(SessionStatus status) noexcept;
std::optional<SessionStatus> parse_session_status(std::string_view text) noexcept;

// One row of `sessions`.
struct SessionRecord {
  std::string id;
  std::string user_id;
  std::string domain;
  std::string policy;
  std::int64_t seed = 0;
  std::optional<double> sensor_reliability;
  SessionStatus status = SessionStatus::open;
  std::int64_t created_at_ms = 0;
  std::optional<std::int64_t> ended_at_ms;
  std::int64_t last_seq = 0;  // seq of the last appended event; 0 = no events yet
  std::string config = "{}";  // opaque JSON
  // SHA-256 hex of the exact domain document the session started with, stored with
  // Store::put_domain_document before create_session (a foreign key: it must exist).
  // std::nullopt for sessions created before schema version 2, or without a document.
  std::optional<std::string> domain_sha256;
  // The replica that owns the open session (schema version 3): the only one that may
  // append to it. std::nullopt = nobody (older sessions, or released at a clean stop);
  // any replica may claim it. See Store's "Replicas and ownership".
  std::optional<std::string> owner_id;

  friend bool operator==(const SessionRecord&, const SessionRecord&) = default;
};

// One row of `replicas`: a d4gr-server process sharing the database. Its lease is
// renewed by heartbeat; a replica whose lease has run out is gone, and any other may
// take over its sessions. Lease times are the DATABASE's clock (milliseconds since the
// Unix epoch), so replicas need not agree on the time.
struct ReplicaRecord {
  std::string id;
  std::string address;   // base URL where the others reach it (http://host:port)
  std::string instance;  // random per process start: two processes with one id are told apart
  std::int64_t started_at_ms = 0;
  std::int64_t heartbeat_at_ms = 0;
  std::int64_t lease_until_ms = 0;
  bool live = false;  // lease_until_ms is still in the future (database clock)

  friend bool operator==(const ReplicaRecord&, const ReplicaRecord&) = default;
};

// Who owns a session now (Store::session_owner).
struct SessionOwner {
  SessionStatus status = SessionStatus::open;
  std::optional<std::string> owner_id;  // nobody when std::nullopt
  std::string owner_address;            // "" when nobody or the owner's row is gone
  bool owner_live = false;              // the owner's lease has not run out
};

// One row of `events`: one input or output of a session, in order. The first event of
// a session has seq 1; each next one has exactly the previous seq + 1.
struct EventRecord {
  std::int64_t seq = 0;
  std::int64_t time_ms = 0;
  std::string kind;     // e.g. "sensor", "question", "speech", "belief" (the server's names)
  std::string payload;  // opaque JSON

  friend bool operator==(const EventRecord&, const EventRecord&) = default;
};

enum class TokenScope { admin, device, caregiver };

// "admin" / "device" / "caregiver", as stored in tokens.scope.
std::string_view to_string(TokenScope scope) noexcept;
std::optional<TokenScope> parse_token_scope(std::string_view text) noexcept;

// One row of `tokens` with its `token_users`. The secret itself is never stored: `hash`
// is the lower-case hex SHA-256 of it (sha256.hpp). A device token has exactly one
// user, a caregiver token any number (the users it may read), an admin token none.
struct TokenRecord {
  std::string id;
  std::string hash;
  TokenScope scope = TokenScope::device;
  std::int64_t created_at_ms = 0;
  std::optional<std::int64_t> revoked_at_ms;
  std::string label;
  std::vector<std::string> user_ids;  // sorted ascending when read back

  bool revoked() const noexcept { return revoked_at_ms.has_value(); }
  friend bool operator==(const TokenRecord&, const TokenRecord&) = default;
};

// Which sessions list_sessions returns. Ordered by (created_at_ms, id) ascending.
struct SessionFilter {
  // Only sessions of these users. An empty set matches nothing (a caregiver assigned
  // nobody sees nothing); std::nullopt means every user.
  std::optional<std::set<std::string>> user_ids;
  std::optional<SessionStatus> status;
  std::int64_t limit = 100;  // clamped to [0, StoreOptions::max_page]
  std::int64_t offset = 0;
};

}  // namespace d4gr::storage
