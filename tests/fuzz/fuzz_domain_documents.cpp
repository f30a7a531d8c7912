// Domain documents (d4gr-domain, docs/domain-format.md) through the loader and
// validator, as the server reads them at start (parse_domain on the file's
// text: duplicate members detected) and as PUT /v1/domains validates them.
//
// Invariants: no exception; a refusal has problems with JSON-pointer paths
// and UTF-8 messages and serialises as the PUT problem; an accepted domain
// passes the engine's own checks and survives domain_to_json -> parse_domain.
#include <cstddef>
#include <cstdint>

#include "common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace d4gr;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto r = api::parse_domain(text);
  if (auto* err = std::get_if<api::LoadError>(&r)) {
    fuzz::check_load_error(*err, "/v1/domains/fuzz");
    return 0;
  }
  const auto& d = std::get<std::shared_ptr<const Domain>>(r);
  fuzz::check(api::valid_domain_name(d->name), "loaded a domain with a bad name", d->name);
  fuzz::check(validate(*d).empty(), "a loaded domain fails the engine's checks");
  const std::string written = api::domain_to_json(*d).dump(2);
  auto again = api::parse_domain(written);
  if (auto* err = std::get_if<api::LoadError>(&again)) fuzz::fail("domain_to_json output does not load", err->summary());
  const auto& d2 = *std::get<std::shared_ptr<const Domain>>(again);
  fuzz::check(api::domain_to_json(d2).dump() == api::domain_to_json(*d).dump(), "domain round trip changed the domain");
  return 0;
}
