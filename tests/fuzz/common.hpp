// Shared by the fuzz targets: the shipped domains, loaded once, and the checks
// every Problem must pass.
//
// A violated invariant calls fail(), which aborts: libFuzzer reports it as a
// crash with the input that caused it. An exception escaping a target is a
// crash too (std::terminate), which is what these targets look for: the
// server's handlers must never see one.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <string_view>

#include "d4gr/api/domain_json.hpp"
#include "d4gr/api/messages.hpp"
#include "d4gr/api/problem.hpp"

namespace d4gr::fuzz {

[[noreturn]] inline void fail(const char* what, std::string_view detail = {}) {
  std::fprintf(stderr, "fuzz invariant violated: %s: %.*s\n", what, static_cast<int>(detail.size()), detail.data());
  std::abort();
}

inline void check(bool ok, const char* what, std::string_view detail = {}) {
  if (!ok) fail(what, detail);
}

// A shipped domain (domains/<name>.json); aborts when it does not load, since
// then every input would test nothing.
inline std::shared_ptr<const Domain> load_shipped(const std::string& name) {
  auto r = api::load_domain_file(std::string(D4GR_DEFAULT_DOMAINS) + "/" + name + ".json");
  if (auto* err = std::get_if<api::LoadError>(&r)) fail("shipped domain does not load", err->summary());
  return std::get<std::shared_ptr<const Domain>>(r);
}

// Every Problem the api builds must be a well-formed refusal and serialise
// with a strict dump() on both transports, whatever `instance` (the raw
// request path, any bytes) and whatever client id.
inline void check_problem(const api::Problem& p, std::string_view instance, const nlohmann::json* client_id = nullptr) {
  check(p.status() >= 400 && p.status() <= 599, "problem status", api::code_name(p.code));
  check(!api::code_name(p.code).empty(), "problem code");
  check(!p.detail.empty(), "problem without a detail", api::code_name(p.code));
  check(api::is_utf8(p.detail), "detail is not UTF-8");
  check(api::is_utf8(p.field), "field is not UTF-8");
  check(p.field.empty() || p.field.front() == '/' || p.field.front() == '?' || p.field == "name",
        "field is not a JSON pointer", p.field);
  const std::string http = api::problem_json(p, instance, "req-1").dump();  // throws on invalid UTF-8
  const std::string ws = api::ws_error_json(p, client_id, 7).dump();
  check(api::is_utf8(http) && api::is_utf8(ws), "serialised problem is not UTF-8");
}

// The LoadError of a domain document as PUT /v1/domains answers it
// (server/src/domain_registry.cpp).
inline api::Problem domain_problem(const api::LoadError& err) {
  api::Problem p{api::errc::invalid_domain, err.summary()};
  for (const auto& pr : err.problems) p.errors.push_back({pr.path, pr.message});
  if (!err.problems.empty()) p.field = err.problems.front().path;
  return p;
}

inline void check_load_error(const api::LoadError& err, std::string_view instance) {
  check(!err.problems.empty(), "a LoadError with no problem");
  for (const auto& pr : err.problems) {
    check(!pr.message.empty(), "a domain problem without a message", pr.path);
    check(pr.path.empty() || pr.path.front() == '/', "a domain problem path is not a JSON pointer", pr.path);
  }
  check_problem(domain_problem(err), instance);
}

}  // namespace d4gr::fuzz
