#include "domain_registry.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "d4gr/api/domain_json.hpp"
#include "d4gr/storage/sha256.hpp"

namespace d4gr::server {

namespace fs = std::filesystem;

namespace {

// Writes `text` to `path` and fsyncs it; an error message on failure.
std::optional<std::string> write_durably(const fs::path& path, const std::string& text) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) return std::string("open: ") + std::strerror(errno);
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string err = std::string("write: ") + std::strerror(errno);
      ::close(fd);
      return err;
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) {
    const std::string err = std::string("fsync: ") + std::strerror(errno);
    ::close(fd);
    return err;
  }
  if (::close(fd) != 0) return std::string("close: ") + std::strerror(errno);
  return std::nullopt;
}

// A rename is durable once the directory holding it is synced.
std::optional<std::string> sync_directory(const fs::path& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return std::string("open directory: ") + std::strerror(errno);
  const int rc = ::fsync(fd);
  const int saved = errno;
  ::close(fd);
  if (rc != 0) return std::string("fsync directory: ") + std::strerror(saved);
  return std::nullopt;
}

domain_registry::version version_of(std::shared_ptr<const Domain> d) {
  domain_registry::version v;
  v.text = api::domain_to_json(*d).dump();
  v.sha256 = storage::sha256_hex(v.text);
  v.domain = std::move(d);
  return v;
}

}  // namespace

std::vector<std::string> domain_registry::load_all() {
  std::vector<std::string> errors;
  std::map<std::string, version> loaded;
  std::error_code ec;
  if (!fs::is_directory(dir_, ec)) return {"domains directory \"" + dir_ + "\" does not exist"};
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir_, ec))
    if (e.is_regular_file() && e.path().extension() == ".json" && e.path().filename().string().front() != '.')
      files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const auto& f : files) {
    auto r = api::load_domain_file(f.string());
    if (auto* err = std::get_if<api::LoadError>(&r)) {
      errors.push_back(f.string() + ": " + err->summary());
      continue;
    }
    auto d = std::get<std::shared_ptr<const Domain>>(r);
    if (loaded.count(d->name)) {
      errors.push_back(f.string() + ": a second domain named \"" + d->name + "\"");
      continue;
    }
    loaded[d->name] = version_of(d);
  }
  if (errors.empty()) {
    std::lock_guard lock(mutex_);
    domains_ = std::move(loaded);
  }
  return errors;
}

std::shared_ptr<const Domain> domain_registry::find(const std::string& name) const {
  std::lock_guard lock(mutex_);
  auto it = domains_.find(name);
  return it == domains_.end() ? nullptr : it->second.domain;
}

std::optional<domain_registry::version> domain_registry::current(const std::string& name) const {
  std::lock_guard lock(mutex_);
  auto it = domains_.find(name);
  if (it == domains_.end()) return std::nullopt;
  return it->second;
}

std::shared_ptr<const Domain> domain_registry::pinned(const std::string& sha256, const std::string& text) {
  {
    std::lock_guard lock(mutex_);
    for (const auto& [name, v] : domains_)
      if (v.sha256 == sha256) return v.domain;
    if (auto it = pinned_.find(sha256); it != pinned_.end()) return it->second;
  }
  auto r = api::parse_domain_document(nlohmann::json::parse(text, nullptr, false));
  auto* d = std::get_if<std::shared_ptr<const Domain>>(&r);
  if (!d) return nullptr;
  std::lock_guard lock(mutex_);
  return pinned_.emplace(sha256, *d).first->second;
}

std::vector<std::shared_ptr<const Domain>> domain_registry::all() const {
  std::lock_guard lock(mutex_);
  std::vector<std::shared_ptr<const Domain>> out;
  for (const auto& [k, v] : domains_) out.push_back(v.domain);
  return out;
}

std::optional<api::Problem> domain_registry::put(const std::string& name, const nlohmann::json& document,
                                                 bool& created) {
  auto r = api::parse_domain_document(document);
  if (auto* err = std::get_if<api::LoadError>(&r)) {
    api::Problem p{api::errc::invalid_domain, err->summary()};
    for (const auto& pr : err->problems) p.errors.push_back({pr.path, pr.message});
    if (!err->problems.empty()) p.field = err->problems.front().path;
    return p;
  }
  auto d = std::get<std::shared_ptr<const Domain>>(r);
  if (d->name != name)
    return api::Problem{api::errc::invalid_domain,
                        "/name \"" + d->name + "\" differs from the name in the path \"" + name + "\"", "/name"};
  // Persist first: a domain the server would forget on restart is not accepted.
  // One writer at a time, so the file on disk and the registry agree on the
  // last PUT; each write has its own temp name, so a crash never leaves a
  // half file under the real name and two writers never share one.
  std::lock_guard write_lock(write_mutex_);
  static std::atomic<std::uint64_t> counter{0};
  const fs::path target = fs::path(dir_) / (name + ".json");
  const fs::path tmp = fs::path(dir_) / ("." + name + ".json." + std::to_string(::getpid()) + "." +
                                         std::to_string(++counter) + ".tmp");
  if (auto err = write_durably(tmp, document.dump(2) + "\n")) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    return api::Problem{api::errc::storage_unavailable, "could not write the domain file: " + *err};
  }
  std::error_code ec;
  fs::rename(tmp, target, ec);
  if (ec) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    return api::Problem{api::errc::storage_unavailable, "could not install the domain file: " + ec.message()};
  }
  if (auto err = sync_directory(dir_))
    return api::Problem{api::errc::storage_unavailable, "could not sync the domains directory: " + *err};
  std::lock_guard lock(mutex_);
  created = domains_.count(name) == 0;
  domains_[name] = version_of(d);
  return std::nullopt;
}

}  // namespace d4gr::server
