// Bearer tokens: who is calling and what they may see.
//
// A token is "d4gr_" + 43 base64url characters (256 random bits). Storage
// keeps only its SHA-256 (storage/sha256.hpp). Scopes (product.md, Security):
//   admin      everything: every session, domains (PUT), tokens
//   device     acts for exactly one user: creates, drives, reads, ends that user's sessions
//   caregiver  reads the sessions of its assigned users (REST reads, WebSocket watch), never writes
// A session outside a token's users is answered 404, exactly like an unknown one.
//
// Lookups are cached for `cache_ms` so a WebSocket storm does not become a
// SQLite storm; a revoked token stops working within that time.
#pragma once

#include <chrono>
#include <cstdint>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <unordered_map>

#include "d4gr/storage/records.hpp"
#include "d4gr/storage/store.hpp"

namespace d4gr::server {

struct principal {
  storage::TokenScope scope = storage::TokenScope::device;
  std::string token_id;
  std::set<std::string> users;

  bool admin() const { return scope == storage::TokenScope::admin; }
  bool can_read(const std::string& user) const { return admin() || users.count(user) > 0; }
  bool can_write(const std::string& user) const {
    return admin() || (scope == storage::TokenScope::device && users.count(user) > 0);
  }
  // The one user of a device token.
  std::optional<std::string> device_user() const {
    if (scope == storage::TokenScope::device && users.size() == 1) return *users.begin();
    return std::nullopt;
  }
};

class authenticator {
 public:
  authenticator(const storage::Store& store, int cache_ms) : store_(store), cache_ms_(cache_ms) {}

  // The principal of a presented secret, or nullopt (unknown, revoked, malformed).
  std::optional<principal> authenticate(std::string_view secret);

  // A fresh secret (not yet stored).
  static std::string new_secret();
  // A fresh random id with a prefix: "tok_9f2c..." (hex).
  static std::string new_id(std::string_view prefix, std::size_t bytes = 12);

 private:
  struct entry {
    std::optional<principal> who;
    std::chrono::steady_clock::time_point expires;
  };
  const storage::Store& store_;
  int cache_ms_;
  std::mutex mutex_;
  std::unordered_map<std::string, entry> cache_;  // by hash
};

// Creates a token in the store; returns the secret (print it once) or an error message.
struct created_token {
  std::string id;
  std::string secret;
};
std::optional<created_token> create_token(storage::Store& store, storage::TokenScope scope,
                                          std::vector<std::string> users, std::string label, storage::Status& status);

}  // namespace d4gr::server
