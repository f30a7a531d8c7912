#include "d4gr/storage/reader_pool.hpp"

#include <algorithm>

namespace d4gr::storage {

ReaderPool::ReaderPool(const std::string& path, std::size_t size,
                       std::chrono::milliseconds busy_timeout, OpenMode mode) {
  size = std::max<std::size_t>(size, 1);
  idle_.reserve(size);
  for (std::size_t i = 0; i < size; ++i) {
    auto db = std::make_unique<Database>(path, mode);
    db->set_busy_timeout(busy_timeout);
    db->exec("PRAGMA foreign_keys = ON; PRAGMA query_only = ON;");
    idle_.push_back(std::move(db));
  }
}

ReaderPool::Lease ReaderPool::acquire() {
  std::unique_lock lock(mutex_);
  available_.wait(lock, [this] { return !idle_.empty(); });
  auto db = std::move(idle_.back());
  idle_.pop_back();
  return Lease(*this, std::move(db));
}

ReaderPool::Lease::~Lease() {
  {
    std::lock_guard lock(pool_->mutex_);
    pool_->idle_.push_back(std::move(db_));
  }
  pool_->available_.notify_one();
}

}  // namespace d4gr::storage
