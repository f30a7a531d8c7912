#include "domain_registry.hpp"

#include <filesystem>
#include <fstream>

#include "d4gr/api/domain_json.hpp"

namespace d4gr::server {

namespace fs = std::filesystem;

std::vector<std::string> domain_registry::load_all() {
  std::vector<std::string> errors;
  std::map<std::string, std::shared_ptr<const Domain>> loaded;
  std::error_code ec;
  if (!fs::is_directory(dir_, ec)) return {"domains directory \"" + dir_ + "\" does not exist"};
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir_, ec))
    if (e.is_regular_file() && e.path().extension() == ".json") files.push_back(e.path());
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
    loaded[d->name] = d;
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
  return it == domains_.end() ? nullptr : it->second;
}

std::vector<std::shared_ptr<const Domain>> domain_registry::all() const {
  std::lock_guard lock(mutex_);
  std::vector<std::shared_ptr<const Domain>> out;
  for (const auto& [k, v] : domains_) out.push_back(v);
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
  const fs::path target = fs::path(dir_) / (name + ".json");
  const fs::path tmp = fs::path(dir_) / ("." + name + ".json.tmp");
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << document.dump(2) << "\n";
    out.flush();
    if (!out) return api::Problem{api::errc::internal, "could not write the domain file"};
  }
  std::error_code ec;
  fs::rename(tmp, target, ec);
  if (ec) return api::Problem{api::errc::internal, "could not install the domain file: " + ec.message()};
  std::lock_guard lock(mutex_);
  created = domains_.count(name) == 0;
  domains_[name] = d;
  return std::nullopt;
}

}  // namespace d4gr::server
