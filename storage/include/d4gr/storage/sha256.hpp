// d4gr/storage/sha256.hpp — SHA-256 (FIPS 180-4), implemented here because d4gr links
// no crypto library. Used to store bearer tokens hashed: the tokens table keeps
// sha256_hex(secret), never the secret. Tokens are long random strings, so a plain
// (unsalted, fast) hash is the right tool; it is not meant for passwords.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

namespace d4gr::storage {

// Incremental hasher: update() any number of times, then finish() once.
class Sha256 {
 public:
  using digest_type = std::array<std::uint8_t, 32>;

  Sha256() noexcept;
  void update(std::string_view data) noexcept;
  void update(const std::uint8_t* data, std::size_t size) noexcept;
  // The digest; the hasher must not be updated afterwards.
  digest_type finish() noexcept;

 private:
  void compress(const std::uint8_t* block) noexcept;

  std::array<std::uint32_t, 8> state_;
  std::array<std::uint8_t, 64> buffer_{};
  std::size_t buffered_ = 0;
  std::uint64_t total_bytes_ = 0;
};

Sha256::digest_type sha256(std::string_view data) noexcept;
// 64 lower-case hex characters.
std::string sha256_hex(std::string_view data);
std::string to_hex(const Sha256::digest_type& digest);

}  // namespace d4gr::storage
