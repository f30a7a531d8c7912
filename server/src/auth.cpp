#include "auth.hpp"

#include <algorithm>
#include <array>
#include <random>

#include "d4gr/storage/sha256.hpp"

namespace d4gr::server {

namespace {

std::int64_t now_ms() {
  using namespace std::chrono;
  return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

void random_bytes(std::uint8_t* out, std::size_t n) {
  std::random_device rd;  // getrandom(2) on Linux
  for (std::size_t i = 0; i < n; i += 4) {
    const std::uint32_t v = rd();
    for (std::size_t k = 0; k < 4 && i + k < n; ++k) out[i + k] = static_cast<std::uint8_t>(v >> (8 * k));
  }
}

bool plausible_secret(std::string_view s) {
  if (s.size() < 16 || s.size() > 256) return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' || c == '-' ||
           c == '.';
  });
}

}  // namespace

std::string authenticator::new_secret() {
  static constexpr char alphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
  std::array<std::uint8_t, 32> b{};
  random_bytes(b.data(), b.size());
  std::string out = "d4gr_";
  // base64url without padding: 32 bytes -> 43 characters.
  std::uint32_t acc = 0;
  int bits = 0;
  for (auto byte : b) {
    acc = (acc << 8) | byte;
    bits += 8;
    while (bits >= 6) {
      out.push_back(alphabet[(acc >> (bits - 6)) & 63]);
      bits -= 6;
    }
  }
  if (bits > 0) out.push_back(alphabet[(acc << (6 - bits)) & 63]);
  return out;
}

std::string authenticator::new_id(std::string_view prefix, std::size_t bytes) {
  std::vector<std::uint8_t> b(bytes);
  random_bytes(b.data(), b.size());
  static constexpr char hex[] = "0123456789abcdef";
  std::string out(prefix);
  for (auto x : b) {
    out.push_back(hex[x >> 4]);
    out.push_back(hex[x & 15]);
  }
  return out;
}

std::optional<principal> authenticator::authenticate(std::string_view secret) {
  if (!plausible_secret(secret)) return std::nullopt;
  const std::string hash = storage::sha256_hex(secret);
  const auto now = std::chrono::steady_clock::now();
  {
    std::lock_guard lock(mutex_);
    if (auto it = cache_.find(hash); it != cache_.end() && it->second.expires > now) return it->second.who;
  }
  std::optional<principal> who;
  if (auto rec = store_.find_token_by_hash(hash); rec && !rec->revoked()) {
    principal p;
    p.scope = rec->scope;
    p.token_id = rec->id;
    p.users.insert(rec->user_ids.begin(), rec->user_ids.end());
    who = std::move(p);
  }
  std::lock_guard lock(mutex_);
  if (cache_.size() > 10000) cache_.clear();  // bounded; unknown secrets must not grow it forever
  cache_[hash] = {who, now + std::chrono::milliseconds(cache_ms_)};
  return who;
}

std::optional<created_token> create_token(storage::Store& store, storage::TokenScope scope,
                                          std::vector<std::string> users, std::string label, storage::Status& status) {
  storage::TokenRecord rec;
  created_token out{authenticator::new_id("tok_"), authenticator::new_secret()};
  rec.id = out.id;
  rec.hash = storage::sha256_hex(out.secret);
  rec.scope = scope;
  rec.created_at_ms = now_ms();
  rec.label = std::move(label);
  std::sort(users.begin(), users.end());
  users.erase(std::unique(users.begin(), users.end()), users.end());
  rec.user_ids = std::move(users);
  status = store.create_token(rec);
  if (!status.ok()) return std::nullopt;
  return out;
}

}  // namespace d4gr::server
