// The loaded task domains, by name. Shared by every session: a session holds
// its own shared_ptr<const Domain>, so replacing a domain (PUT) never changes a
// running session — new sessions get the new document.
//
// Every *.json file at the top of the domains directory is loaded at start;
// any file that does not validate stops the start (nothing half-loaded).
// A PUT writes `<dir>/<name>.json` atomically and durably (a uniquely named
// file beside it, fsync, rename, fsync of the directory) before it answers,
// so an acknowledged domain survives a crash. Files starting with "." (temp
// files a crash left behind) are never loaded.
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "d4gr/api/problem.hpp"
#include "d4gr/domain.hpp"

namespace d4gr::server {

class domain_registry {
 public:
  explicit domain_registry(std::string dir) : dir_(std::move(dir)) {}

  // Loads the directory; returns the error messages (empty on success).
  std::vector<std::string> load_all();

  std::shared_ptr<const Domain> find(const std::string& name) const;
  std::vector<std::shared_ptr<const Domain>> all() const;  // by name

  // A domain as sessions pin it: its canonical text (domain_to_json, compact)
  // and that text's SHA-256. A session stores the text once and keeps the
  // hash, so it replays against exactly the document it started with.
  struct version {
    std::shared_ptr<const Domain> domain;
    std::string sha256;
    std::string text;
  };
  std::optional<version> current(const std::string& name) const;
  // The domain of a pinned document: the loaded one when it is current, a
  // cached one, or `text` parsed. nullptr when `text` does not load.
  std::shared_ptr<const Domain> pinned(const std::string& sha256, const std::string& text);

  // Validates `document` fully and installs it under `name`. created = new name.
  // The problem (422 with every path) when it does not validate.
  std::optional<api::Problem> put(const std::string& name, const nlohmann::json& document, bool& created);

 private:
  std::string dir_;
  mutable std::mutex mutex_;
  std::mutex write_mutex_;  // one PUT writes at a time
  std::map<std::string, version> domains_;
  std::map<std::string, std::shared_ptr<const Domain>> pinned_;  // by sha256: older documents sessions still use
};

}  // namespace d4gr::server
