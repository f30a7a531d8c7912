#include "d4gr/api/resources.hpp"

namespace d4gr::api {

using nlohmann::json;

json session_json(const storage::SessionRecord& r) {
  json j{{"id", r.id},
         {"user_id", r.user_id},
         {"domain", r.domain},
         {"policy", r.policy},
         {"seed", r.seed},
         {"status", storage::to_string(r.status)},
         {"created_at", r.created_at_ms},
         {"last_seq", r.last_seq}};
  j["sensor_reliability"] = r.sensor_reliability ? json(*r.sensor_reliability) : json(nullptr);
  j["ended_at"] = r.ended_at_ms ? json(*r.ended_at_ms) : json(nullptr);
  j["owner"] = r.owner_id && r.status == storage::SessionStatus::open ? json(*r.owner_id) : json(nullptr);
  return j;
}

json token_json(const storage::TokenRecord& t) {
  json j{{"id", t.id}, {"scope", storage::to_string(t.scope)}, {"user_ids", t.user_ids}, {"label", t.label},
         {"created_at", t.created_at_ms}};
  j["revoked_at"] = t.revoked_at_ms ? json(*t.revoked_at_ms) : json(nullptr);
  return j;
}

json created_token_json(const std::string& id, const std::string& secret, std::string_view scope,
                        const std::vector<std::string>& user_ids, const std::string& label) {
  return {{"id", id}, {"token", secret}, {"scope", scope}, {"user_ids", user_ids}, {"label", label}};
}

json domain_summary_json(const Domain& d) {
  json goals = json::array();
  for (MethodId g : d.goals)
    goals.push_back({{"name", d.methods[static_cast<std::size_t>(g)].name}, {"text", d.methods[static_cast<std::size_t>(g)].text}});
  std::size_t sensors = 0;
  for (const auto& a : d.attributes) sensors += a.has_sensor ? 1 : 0;
  return {{"name", d.name}, {"title", d.title}, {"goals", std::move(goals)},
          {"steps", d.steps.size()}, {"sensors", sensors}, {"default_reliability", d.default_reliability}};
}

json owner_redirect_json(const std::string& session_id, const std::string& owner_id, const std::string& location) {
  return {{"session_id", session_id}, {"owner", owner_id}, {"location", location}};
}

}  // namespace d4gr::api
