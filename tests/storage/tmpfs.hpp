// A small tmpfs mounted on a fresh directory, for tests that need a disk that really
// fills up or really turns read-only. Needs root (CAP_SYS_ADMIN); when mount(2) fails,
// mounted() is false and skip_reason() says why, for GTEST_SKIP(). Always unmounted (and
// its directory removed) in the destructor.
#pragma once

#include <errno.h>
#include <fcntl.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mount.h>
#include <unistd.h>

#include <algorithm>
#include <cstddef>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

namespace d4gr::storage::test {

class Tmpfs {
 public:
  explicit Tmpfs(std::size_t size_bytes) {
    std::string pattern = (std::filesystem::temp_directory_path() / "d4gr-tmpfs-XXXXXX").string();
    if (::mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
    path_ = pattern;
    const std::string options = "size=" + std::to_string(size_bytes) + ",mode=0700";
    if (::mount("tmpfs", path_.c_str(), "tmpfs", 0, options.c_str()) == 0) {
      mounted_ = true;
    } else {
      skip_reason_ = std::string("cannot mount a tmpfs (needs root): ") + ::strerror(errno);
    }
  }
  ~Tmpfs() {
    if (mounted_ && ::umount2(path_.c_str(), 0) != 0) ::umount2(path_.c_str(), MNT_DETACH);
    ::rmdir(path_.c_str());
  }
  Tmpfs(const Tmpfs&) = delete;
  Tmpfs& operator=(const Tmpfs&) = delete;

  bool mounted() const noexcept { return mounted_; }
  const std::string& skip_reason() const noexcept { return skip_reason_; }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

  // mount -o remount,ro / rw. Returns the errno text on failure, empty on success.
  std::string remount(bool read_only) {
    const unsigned long flags = read_only ? (MS_REMOUNT | MS_RDONLY) : MS_REMOUNT;
    if (::mount("tmpfs", path_.c_str(), "tmpfs", flags, nullptr) == 0) return {};
    return ::strerror(errno);
  }

  // Writes `bytes` bytes to `name`; false when the file system refused some of them.
  bool write_file(const std::string& name, std::size_t bytes) {
    const int fd = ::open(file(name).c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
    if (fd < 0) return false;
    const std::vector<char> chunk(64 * 1024, 'r');
    std::size_t left = bytes;
    while (left > 0) {
      const ssize_t n = ::write(fd, chunk.data(), std::min(left, chunk.size()));
      if (n <= 0) break;
      left -= static_cast<std::size_t>(n);
    }
    ::close(fd);
    return left == 0;
  }

  // Writes `name` until the file system refuses (ENOSPC), so the disk is full.
  // Returns the bytes written.
  std::size_t fill(const std::string& name) {
    const int fd = ::open(file(name).c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
    if (fd < 0) throw std::runtime_error("cannot create the filler file");
    std::size_t total = 0;
    for (std::size_t chunk : {std::size_t{64 * 1024}, std::size_t{4096}, std::size_t{512}}) {
      const std::vector<char> bytes(chunk, 'x');
      for (;;) {
        const ssize_t n = ::write(fd, bytes.data(), bytes.size());
        if (n <= 0) break;
        total += static_cast<std::size_t>(n);
      }
    }
    ::close(fd);
    return total;
  }

 private:
  std::filesystem::path path_;
  bool mounted_ = false;
  std::string skip_reason_;
};

}  // namespace d4gr::storage::test
