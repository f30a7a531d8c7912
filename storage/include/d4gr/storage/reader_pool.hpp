// d4gr/storage/reader_pool.hpp — a small pool of read-only connections.
//
// Used by Store. WAL lets readers run concurrently with the writer and with each
// other, each on its own snapshot; a connection is not thread-safe, so a reader checks
// one out (Lease), uses it alone, and gives it back when the lease ends. With all
// connections leased, acquire() waits for one — reads are short single statements.
// Connections are opened read-write but with PRAGMA query_only, so the WAL index can be
// maintained while no reader can ever write.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "d4gr/storage/sqlite.hpp"

namespace d4gr::storage {

class ReaderPool {
 public:
  class Lease {
   public:
    Lease(ReaderPool& pool, std::unique_ptr<Database> db) noexcept
        : pool_(&pool), db_(std::move(db)) {}
    ~Lease();
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;

    Database& db() const noexcept { return *db_; }

   private:
    ReaderPool* pool_;
    std::unique_ptr<Database> db_;
  };

  // `mode` is read_write (see above) or read_only_immutable (a read-only file system).
  ReaderPool(const std::string& path, std::size_t size, std::chrono::milliseconds busy_timeout,
             OpenMode mode = OpenMode::read_write);

  Lease acquire();

 private:
  std::mutex mutex_;
  std::condition_variable available_;
  std::vector<std::unique_ptr<Database>> idle_;
};

}  // namespace d4gr::storage
