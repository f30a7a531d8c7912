// Scenario documents (d4gr-scenario) through parse_scenario, against the
// shipped domain the document names (kitchen when it names none we have), as
// d4gr-eval loads domains/scenarios/<domain>/*.json.
//
// Invariants: no exception; a refusal has problems with pointer paths and
// UTF-8 messages; an accepted scenario survives scenario_to_json ->
// parse_scenario unchanged.
#include <cstddef>
#include <cstdint>

#include "common.hpp"

namespace {

using namespace d4gr;
std::shared_ptr<const Domain> g_domains[3];

const Domain& domain_named(std::string_view text) {
  // A cheap look at "domain" (no exceptions); the real parse follows.
  const auto j = nlohmann::json::parse(text.begin(), text.end(), nullptr, false);
  if (j.is_object())
    if (auto it = j.find("domain"); it != j.end() && it->is_string())
      for (const auto& d : g_domains)
        if (d->name == it->get_ref<const std::string&>()) return *d;
  return *g_domains[0];
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  g_domains[0] = fuzz::load_shipped("kitchen");
  g_domains[1] = fuzz::load_shipped("blocks");
  g_domains[2] = fuzz::load_shipped("wang2017-kitchen");
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const Domain& domain = domain_named(text);
  auto r = api::parse_scenario(text, domain);
  if (auto* err = std::get_if<api::LoadError>(&r)) {
    fuzz::check_load_error(*err, "/scenario");
    return 0;
  }
  const auto& s = std::get<Scenario>(r);
  const std::string written = api::scenario_to_json(s, domain).dump(2);
  auto again = api::parse_scenario(written, domain);
  if (auto* err = std::get_if<api::LoadError>(&again)) fuzz::fail("scenario_to_json output does not load", err->summary());
  fuzz::check(api::scenario_to_json(std::get<Scenario>(again), domain).dump() == api::scenario_to_json(s, domain).dump(),
              "scenario round trip changed the scenario");
  return 0;
}
