// d4gr/api/resources.hpp — the JSON of the server's stored resources: sessions, tokens,
// domain summaries, and the redirect to a session's owning replica. The REST replies
// use these and nothing else, so docs/openapi.yaml has one place to agree with.
//
// The records are the storage room's plain value types (records.hpp); nothing here
// reads or writes storage.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "d4gr/domain.hpp"
#include "d4gr/storage/records.hpp"

namespace d4gr::api {

// {id, user_id, domain, policy, seed, status, created_at, ended_at, last_seq,
//  sensor_reliability, owner} — owner is the replica that serves it now, or null.
nlohmann::json session_json(const storage::SessionRecord& r);

// {id, scope, user_ids, label, created_at, revoked_at}: never the secret or its hash.
nlohmann::json token_json(const storage::TokenRecord& t);
// The one reply that carries a secret, once: POST /v1/tokens.
nlohmann::json created_token_json(const std::string& id, const std::string& secret, std::string_view scope,
                                  const std::vector<std::string>& user_ids, const std::string& label);

// {name, title, goals:[{name,text}], steps, sensors, default_reliability}
nlohmann::json domain_summary_json(const Domain& d);

// The body of a 307 to the replica that owns a session: {session_id, owner, location}.
nlohmann::json owner_redirect_json(const std::string& session_id, const std::string& owner_id,
                                   const std::string& location);

}  // namespace d4gr::api
