// d4gr-server: the product's server and its operator commands.
//
//   d4gr-server serve --port P --bind ADDR --db PATH --domains DIR [--workers N ...]
//   d4gr-server token create --db PATH --scope admin|device|caregiver [--user U ...] [--label L]
//   d4gr-server token list --db PATH
//   d4gr-server token revoke ID --db PATH
//   d4gr-server backup PATH --db PATH
//
// Every flag also reads D4GR_<FLAG> (e.g. D4GR_PORT, D4GR_DB); a flag wins.
#include <chrono>
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include "auth.hpp"
#include "config.hpp"
#include "d4gr/api/rules.hpp"
#include "d4gr/storage/postgres.hpp"
#include "d4gr/storage/store.hpp"
#include "logger.hpp"
#include "server.hpp"

using namespace d4gr::server;
namespace storage = d4gr::storage;

namespace {

void usage() {
  std::fprintf(stderr,
               "usage:\n"
               "  d4gr-server serve [flags]\n"
               "  d4gr-server token create --db PATH --scope admin|device|caregiver [--user U ...] [--label L]\n"
               "  d4gr-server token list --db PATH\n"
               "  d4gr-server token revoke ID --db PATH\n"
               "  d4gr-server backup PATH --db PATH\n"
               "flags (each also from its environment variable):\n%s",
               config_help().c_str());
}

// Pulls "--name value" pairs for `name` out of args (repeatable flags).
std::vector<std::string> take_repeated(std::vector<std::string>& args, const std::string& name) {
  std::vector<std::string> values, rest;
  for (std::size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--" + name && i + 1 < args.size()) values.push_back(args[++i]);
    else if (args[i].rfind("--" + name + "=", 0) == 0) values.push_back(args[i].substr(name.size() + 3));
    else rest.push_back(args[i]);
  }
  args = std::move(rest);
  return values;
}

std::optional<storage::Store> open_store(const Config& cfg) {
  try {
    return storage::Store::open(cfg.db);
  } catch (const std::exception& ex) {
    const std::string name = storage::is_postgres_url(cfg.db) ? storage::redact_postgres_url(cfg.db) : cfg.db;
    std::fprintf(stderr, "d4gr-server: cannot open %s: %s\n", name.c_str(), ex.what());
    return std::nullopt;
  }
}

int token_command(std::vector<std::string> args) {
  if (args.empty()) return usage(), 2;
  const std::string verb = args.front();
  args.erase(args.begin());
  auto users = take_repeated(args, "user");
  auto scopes = take_repeated(args, "scope");
  auto labels = take_repeated(args, "label");
  Config cfg = default_config();
  std::vector<std::string> rest;
  if (auto err = parse_config(args, cfg, rest)) return std::fprintf(stderr, "d4gr-server: %s\n", err->c_str()), 2;
  if (verb == "create") {
    if (scopes.size() != 1) return std::fprintf(stderr, "d4gr-server: token create needs one --scope\n"), 2;
    auto scope = storage::parse_token_scope(scopes[0]);
    if (!scope) return std::fprintf(stderr, "d4gr-server: --scope must be admin, device or caregiver\n"), 2;
    if (*scope == storage::TokenScope::device && users.size() != 1)
      return std::fprintf(stderr, "d4gr-server: a device token needs exactly one --user\n"), 2;
    if (*scope == storage::TokenScope::admin && !users.empty())
      return std::fprintf(stderr, "d4gr-server: an admin token takes no --user\n"), 2;
    for (const auto& u : users)
      if (!d4gr::api::valid_user_id(u))
        return std::fprintf(stderr, "d4gr-server: --user \"%s\": a user id is %s\n", u.c_str(),
                            std::string(d4gr::api::kUserIdRule).c_str()),
               2;
    auto store = open_store(cfg);
    if (!store) return 1;
    storage::Status st;
    auto t = create_token(*store, *scope, users, labels.empty() ? std::string() : labels[0], st);
    if (!t) return std::fprintf(stderr, "d4gr-server: %s\n", st.to_string().c_str()), 1;
    std::fprintf(stderr, "created token %s (%s)\n", t->id.c_str(), scopes[0].c_str());
    std::printf("%s\n", t->secret.c_str());  // the only thing on stdout
    return 0;
  }
  if (verb == "list") {
    auto store = open_store(cfg);
    if (!store) return 1;
    for (const auto& t : store->list_tokens()) {
      std::string u;
      for (const auto& x : t.user_ids) u += (u.empty() ? "" : ",") + x;
      std::printf("%s\t%s\t%s\t%s\t%s\n", t.id.c_str(), std::string(storage::to_string(t.scope)).c_str(), u.c_str(),
                  t.revoked() ? "revoked" : "active", t.label.c_str());
    }
    return 0;
  }
  if (verb == "revoke") {
    if (rest.size() != 1) return std::fprintf(stderr, "d4gr-server: token revoke ID\n"), 2;
    auto store = open_store(cfg);
    if (!store) return 1;
    using namespace std::chrono;
    auto st = store->revoke_token(rest[0], duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count());
    if (!st.ok()) return std::fprintf(stderr, "d4gr-server: %s\n", st.to_string().c_str()), 1;
    return 0;
  }
  return usage(), 2;
}

int backup_command(std::vector<std::string> args) {
  Config cfg = default_config();
  std::vector<std::string> rest;
  if (auto err = parse_config(args, cfg, rest)) return std::fprintf(stderr, "d4gr-server: %s\n", err->c_str()), 2;
  if (rest.size() != 1) return std::fprintf(stderr, "usage: d4gr-server backup PATH --db DB\n"), 2;
  auto store = open_store(cfg);
  if (!store) return 1;
  auto st = store->backup_to(rest[0]);
  if (st.code() == storage::errc::not_supported)
    return std::fprintf(stderr, "d4gr-server: backup is for SQLite databases; on PostgreSQL use pg_dump\n"), 2;
  if (!st.ok()) return std::fprintf(stderr, "d4gr-server: backup failed: %s\n", st.to_string().c_str()), 1;
  std::fprintf(stderr, "backup of %s written to %s\n", cfg.db.c_str(), rest[0].c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty() || args[0] == "--help" || args[0] == "-h" || args[0] == "help") return usage(), args.empty() ? 2 : 0;
  const std::string cmd = args.front();
  args.erase(args.begin());
  if (cmd == "token") return token_command(std::move(args));
  if (cmd == "backup") return backup_command(std::move(args));
  if (cmd != "serve") return usage(), 2;
  Config cfg = default_config();
  std::vector<std::string> rest;
  if (auto err = parse_config(args, cfg, rest)) return std::fprintf(stderr, "d4gr-server: %s\n", err->c_str()), 2;
  if (!rest.empty()) return std::fprintf(stderr, "d4gr-server: unexpected argument \"%s\"\n", rest[0].c_str()), 2;
  logger log(logger::level_from_string(cfg.log_level));
  return run_server(cfg, log);
}
