// REST request bodies through the api parsers of every endpoint that takes one.
//
// Input: byte 0 selects the endpoint (mod 5), the rest is the body:
//   0 POST /v1/sessions               parse_create_session
//   1 POST /v1/sessions/{id}/events   parse_sensor_event (kitchen domain)
//   2 POST /v1/sessions/{id}/speech   parse_speech
//   3 POST /v1/tokens                 parse_create_token
//   4 PUT  /v1/domains/{name}         parse_domain_document (the registry's validation)
// As the server does, parse_document runs first. Every refusal must be a
// Problem that serialises strictly; every acceptance must satisfy the rules
// the endpoint documents.
#include <cstddef>
#include <cstdint>

#include "common.hpp"

namespace {

using namespace d4gr;
using nlohmann::json;

std::shared_ptr<const Domain> g_kitchen;

// The server's limits (server/src/config.hpp defaults are these).
api::JsonLimits limits() { return api::JsonLimits{}; }

template <class T>
bool refused(const api::Result<T>& r, std::string_view instance) {
  if (r.ok()) return false;
  fuzz::check_problem(r.problem(), instance);
  return true;
}

void create_session(const json& body, std::string_view instance) {
  auto r = api::parse_create_session(body, limits());
  if (refused(r, instance)) return;
  fuzz::check(!r->domain.empty(), "accepted an empty domain");
  if (r->user_id) fuzz::check(api::valid_user_id(*r->user_id), "accepted a bad user id", *r->user_id);
  if (r->sensor_reliability) fuzz::check(api::valid_sensor_reliability(*r->sensor_reliability), "accepted a reliability");
  if (r->seed) fuzz::check(*r->seed < (std::uint64_t{1} << 63), "accepted a seed >= 2^63");
}

void sensor_event(const json& body, std::string_view instance) {
  auto r = api::parse_sensor_event(body, *g_kitchen);
  if (refused(r, instance)) return;
  fuzz::check(!r->readings.empty(), "accepted no readings");
  for (const auto& reading : r->readings) {
    const auto a = static_cast<std::size_t>(reading.attribute);
    fuzz::check(a < g_kitchen->attributes.size() && g_kitchen->attributes[a].has_sensor, "reading of no sensor");
    fuzz::check(static_cast<std::size_t>(reading.value) < g_kitchen->attributes[a].values.size(), "reading value");
  }
  if (r->time_ms) fuzz::check(*r->time_ms >= 0, "accepted a negative time");
  (void)api::readings_json(*g_kitchen, r->readings).dump();
}

void speech(const json& body, std::string_view instance) {
  auto r = api::parse_speech(body, limits());
  if (refused(r, instance)) return;
  fuzz::check(r->text.size() <= limits().max_speech, "accepted a long speech");
  (void)json{{"text", r->text}}.dump();  // the history's speech event
}

void create_token(const json& body, std::string_view instance) {
  auto r = api::parse_create_token(body, limits());
  if (refused(r, instance)) return;
  for (const auto& u : r->user_ids) fuzz::check(api::valid_user_id(u), "token with a bad user id", u);
  if (r->scope == api::TokenScope::admin) fuzz::check(r->user_ids.empty(), "admin token with users");
  if (r->scope == api::TokenScope::device) fuzz::check(r->user_ids.size() == 1, "device token without one user");
  fuzz::check(r->label.size() <= api::kMaxTokenLabelLength, "token label too long");
  (void)json{{"scope", api::to_string(r->scope)}, {"user_ids", r->user_ids}, {"label", r->label}}.dump();
}

void put_domain(const json& body, std::string_view instance) {
  auto r = api::parse_domain_document(body);
  if (auto* err = std::get_if<api::LoadError>(&r)) return fuzz::check_load_error(*err, instance);
  const auto& d = std::get<std::shared_ptr<const Domain>>(r);
  fuzz::check(api::valid_domain_name(d->name), "loaded a domain with a bad name", d->name);
  // The registry writes document.dump(2); a restart reads it back.
  const std::string file = body.dump(2);
  auto again = api::parse_domain(file);
  if (auto* err = std::get_if<api::LoadError>(&again)) fuzz::fail("an accepted domain does not load back", err->summary());
  (void)api::domain_to_json(*d).dump();
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  g_kitchen = fuzz::load_shipped("kitchen");
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const int endpoint = data[0] % 5;
  const std::string_view body(reinterpret_cast<const char*>(data + 1), size - 1);
  // The raw request path can be any bytes: use the body's head as `instance`.
  const std::string_view instance = body.substr(0, 48);
  api::JsonLimits doc_limits = limits();
  if (endpoint == 4) doc_limits.max_depth = 32;  // PUT /v1/domains allows deeper documents
  auto doc = api::parse_document(body, doc_limits);
  if (refused(doc, instance)) {
    fuzz::check(doc.problem().status() == 400 || doc.problem().code == api::errc::string_too_long,
                "parse_document refusal is neither 400 nor string_too_long", api::code_name(doc.problem().code));
    return 0;
  }
  switch (endpoint) {
    case 0: create_session(*doc, instance); break;
    case 1: sensor_event(*doc, instance); break;
    case 2: speech(*doc, instance); break;
    case 3: create_token(*doc, instance); break;
    default: put_domain(*doc, instance); break;
  }
  return 0;
}
