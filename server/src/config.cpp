#include "config.hpp"

#include <cctype>
#include <charconv>
#include <cstdlib>
#include <functional>
#include <sstream>
#include <thread>

namespace d4gr::server {

namespace {

struct Flag {
  const char* name;  // without "--"
  std::function<std::optional<std::string>(const std::string&)> set;
  std::function<std::string()> show;
};

template <class T>
std::optional<std::string> parse_number(const std::string& text, T& out, const char* name) {
  T v{};
  const char* b = text.data();
  const char* e = b + text.size();
  auto [p, ec] = std::from_chars(b, e, v);
  if (ec != std::errc{} || p != e) return std::string("--") + name + ": not a number: \"" + text + "\"";
  out = v;
  return std::nullopt;
}

std::optional<std::string> parse_double(const std::string& text, double& out, const char* name) {
  char* end = nullptr;
  double v = std::strtod(text.c_str(), &end);
  if (text.empty() || end != text.c_str() + text.size()) return std::string("--") + name + ": not a number: \"" + text + "\"";
  out = v;
  return std::nullopt;
}

std::optional<std::string> parse_bool(const std::string& text, bool& out, const char* name) {
  if (text == "1" || text == "true" || text == "yes" || text == "on") out = true;
  else if (text == "0" || text == "false" || text == "no" || text == "off") out = false;
  else return std::string("--") + name + ": not a boolean: \"" + text + "\"";
  return std::nullopt;
}

template <class T>
Flag num(const char* name, T& field) {
  return {name, [&field, name](const std::string& s) { return parse_number(s, field, name); },
          [&field] { return std::to_string(field); }};
}
Flag dbl(const char* name, double& field) {
  return {name, [&field, name](const std::string& s) { return parse_double(s, field, name); },
          [&field] { std::ostringstream o; o << field; return o.str(); }};
}
Flag str(const char* name, std::string& field) {
  return {name, [&field](const std::string& s) -> std::optional<std::string> { field = s; return std::nullopt; },
          [&field] { return field; }};
}
Flag boo(const char* name, bool& field) {
  return {name, [&field, name](const std::string& s) { return parse_bool(s, field, name); },
          [&field] { return std::string(field ? "true" : "false"); }};
}

std::vector<Flag> flags_of(Config& c) {
  Limits& l = c.limits;
  return {
      str("bind", c.bind), num("port", c.port), str("port-file", c.port_file), str("db", c.db),
      str("domains", c.domains), str("web", c.web), num("threads", c.threads), num("workers", c.workers),
      str("log-level", c.log_level), boo("access-log", c.access_log), boo("access-log-probes", c.access_log_probes),
      str("cors-origin", c.cors_origin), num("shutdown-timeout", c.shutdown_timeout_s),
      num("token-cache-ms", c.token_cache_ms), num("store-queue", c.store_queue), num("store-batch", c.store_batch),
      str("replica-id", c.replica_id), str("advertise-url", c.advertise_url), num("lease-ms", c.lease_ms),
      num("max-body-bytes", l.max_body_bytes), num("max-domain-bytes", l.max_domain_bytes),
      num("max-header-bytes", l.max_header_bytes), num("max-json-depth", l.max_json_depth),
      num("max-string-length", l.max_string_length), num("max-speech-length", l.max_speech_length),
      num("max-sessions-per-user", l.max_sessions_per_user), dbl("events-per-second", l.events_per_second),
      dbl("events-burst", l.events_burst), num("session-queue", l.session_queue),
      num("ws-max-message-bytes", l.ws_max_message_bytes), num("ws-queue-messages", l.ws_queue_messages),
      num("ws-queue-bytes", l.ws_queue_bytes), num("ws-send-buffer", l.ws_send_buffer), num("ws-idle-timeout", l.ws_idle_timeout_s),
      num("http-timeout", l.http_timeout_s), num("max-page", l.max_page), num("max-connections", l.max_connections),
  };
}

std::string env_name(const char* flag) {
  std::string s = "D4GR_";
  for (const char* p = flag; *p; ++p) s.push_back(*p == '-' ? '_' : static_cast<char>(std::toupper(*p)));
  return s;
}

}  // namespace

bool valid_replica_id(const std::string& id) {
  if (id.empty() || id.size() > 64) return false;
  for (char ch : id)
    if (!(std::isalnum(static_cast<unsigned char>(ch)) || ch == '_' || ch == '.' || ch == '-')) return false;
  return true;
}

Config default_config() {
  Config c;
  const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
  c.workers = static_cast<int>(hw);
  c.threads = static_cast<int>(std::max(1u, hw / 2));
  return c;
}

std::optional<std::string> parse_config(const std::vector<std::string>& args, Config& config,
                                        std::vector<std::string>& rest) {
  auto flags = flags_of(config);
  // The environment first, so flags override it.
  for (auto& f : flags)
    if (const char* v = std::getenv(env_name(f.name).c_str()))
      if (auto err = f.set(v)) return env_name(f.name) + ": " + *err;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a.rfind("--", 0) != 0) {
      rest.push_back(a);
      continue;
    }
    std::string name = a.substr(2), value;
    bool has_value = false;
    if (auto eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      has_value = true;
    }
    Flag* flag = nullptr;
    for (auto& f : flags)
      if (name == f.name) flag = &f;
    if (!flag) return "unknown flag --" + name;
    if (!has_value) {
      if (i + 1 >= args.size()) return "--" + name + " needs a value";
      value = args[++i];
    }
    if (auto err = flag->set(value)) return err;
  }
  if (config.port < 0 || config.port > 65535) return std::string("--port must be in [0, 65535]");
  if (config.threads < 1 || config.workers < 1) return std::string("--threads and --workers must be at least 1");
  if (config.limits.events_per_second <= 0 || config.limits.events_burst < 1)
    return std::string("--events-per-second must be > 0 and --events-burst >= 1");
  if (config.token_cache_ms < 0) return std::string("--token-cache-ms must not be negative");
  if (config.shutdown_timeout_s < 1) return std::string("--shutdown-timeout must be at least 1");
  if (config.limits.http_timeout_s < 1) return std::string("--http-timeout must be at least 1");
  if (config.limits.ws_idle_timeout_s < 1) return std::string("--ws-idle-timeout must be at least 1");
  if (config.lease_ms < 400 || config.lease_ms > 600000) return std::string("--lease-ms must be in [400, 600000]");
  if (!valid_replica_id(config.replica_id))
    return std::string("--replica-id is 1 to 64 of [A-Za-z0-9_.-]: \"") + config.replica_id + "\"";
  if (!config.advertise_url.empty() && config.advertise_url.rfind("http://", 0) != 0 &&
      config.advertise_url.rfind("https://", 0) != 0)
    return std::string("--advertise-url must start with http:// or https://");
  while (!config.advertise_url.empty() && config.advertise_url.back() == '/') config.advertise_url.pop_back();
  return std::nullopt;
}

std::string config_help() {
  Config c = default_config();
  std::ostringstream o;
  for (auto& f : flags_of(c)) o << "  --" << f.name << "  (" << env_name(f.name) << ", default " << f.show() << ")\n";
  return o.str();
}

}  // namespace d4gr::server
