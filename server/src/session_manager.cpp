#include "session_manager.hpp"

#include <atomic>
#include <random>
#include <thread>

#include "auth.hpp"
#include "store_status.hpp"

namespace d4gr::server {

namespace {
std::int64_t now_ms() {
  using namespace std::chrono;
  return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}
}  // namespace

session_manager::session_manager(net::io_context& ioc, session_context& ctx, domain_registry& domains)
    : ioc_(ioc), ctx_(ctx), domains_(domains) {
  ctx_.on_ended = [this](const std::string& id) { forget(id); };
}

std::size_t session_manager::restore_all(int threads) {
  const auto records = ctx_.store.open_sessions();
  std::atomic<std::size_t> next{0}, restored{0};
  auto work = [&] {
    for (std::size_t i; (i = next++) < records.size();) {
      const auto& rec = records[i];
      // The exact document the session started with; by name only for
      // sessions older than pinned documents.
      std::shared_ptr<const Domain> domain;
      if (rec.domain_sha256) {
        auto text = ctx_.store.get_domain_document(*rec.domain_sha256);
        if (text) domain = domains_.pinned(*rec.domain_sha256, *text);
      } else {
        domain = domains_.find(rec.domain);
      }
      if (!domain) {
        ctx_.log.error("cannot restore session: its domain is not loaded",
                       {{"session_id", rec.id}, {"domain", rec.domain}});
        continue;
      }
      auto s = std::make_shared<live_session>(ctx_, net::make_strand(ioc_), rec, domain);
      if (auto err = s->restore(ctx_.store.all_events(rec.id))) {
        ctx_.log.error("cannot restore session", {{"session_id", rec.id}, {"error", *err}});
        continue;
      }
      {
        std::lock_guard lock(mutex_);
        sessions_[rec.id] = s;
      }
      ctx_.stats.sessions_open++;
      restored++;
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  return restored.load();
}

std::shared_ptr<live_session> session_manager::find(const std::string& id) const {
  std::lock_guard lock(mutex_);
  auto it = sessions_.find(id);
  return it == sessions_.end() ? nullptr : it->second;
}

std::vector<std::shared_ptr<live_session>> session_manager::all() const {
  std::lock_guard lock(mutex_);
  std::vector<std::shared_ptr<live_session>> out;
  for (const auto& [k, v] : sessions_) out.push_back(v);
  return out;
}

std::size_t session_manager::size() const {
  std::lock_guard lock(mutex_);
  return sessions_.size();
}

void session_manager::forget(const std::string& id) {
  std::lock_guard lock(mutex_);
  sessions_.erase(id);
}

api::Result<storage::SessionRecord> session_manager::create(const api::CreateSession& request,
                                                            const std::string& user_id) {
  auto version = domains_.current(request.domain);
  if (!version)
    return api::Problem{api::errc::unknown_domain, "no domain named \"" + request.domain + "\" is loaded", "/domain"};
  const auto& domain = version->domain;
  storage::SessionRecord rec;
  rec.id = authenticator::new_id("ses_", 12);
  rec.user_id = user_id;
  rec.domain = request.domain;
  rec.policy = std::string(to_string(request.policy));
  if (request.seed) {
    rec.seed = static_cast<std::int64_t>(*request.seed);
  } else {
    std::random_device rd;
    // 53 bits: exact in every JSON client.
    rec.seed = static_cast<std::int64_t>(((static_cast<std::uint64_t>(rd()) << 32) | rd()) & ((1ULL << 53) - 1));
  }
  rec.sensor_reliability = request.sensor_reliability;
  rec.status = storage::SessionStatus::open;
  rec.created_at_ms = now_ms();
  // "preset" pins the recognizer, so a restore replays with the one the session ran.
  nlohmann::json config{{"policy", rec.policy}, {"seed_given", request.seed.has_value()}, {"preset", "default"}};
  if (rec.sensor_reliability) config["sensor_reliability"] = *rec.sensor_reliability;
  rec.config = config.dump();
  rec.domain_sha256 = version->sha256;

  auto s = std::make_shared<live_session>(ctx_, net::make_strand(ioc_), rec, domain);
  if (auto err = s->restore({})) return api::Problem{api::errc::internal, "cannot start the engine: " + *err};

  std::lock_guard create_lock(create_mutex_);
  if (static_cast<std::size_t>(ctx_.store.count_open_sessions_for_user(user_id)) >= ctx_.limits.max_sessions_per_user)
    return api::Problem{api::errc::too_many_sessions,
                        "user \"" + user_id + "\" already has " + std::to_string(ctx_.limits.max_sessions_per_user) +
                            " open sessions; end one first",
                        "/user_id"};
  if (!stored_documents_.count(version->sha256)) {
    // Pin the document first: the session row refers to it.
    if (auto st = ctx_.store.put_domain_document(version->domain->name, version->sha256, version->text, rec.created_at_ms);
        !st.ok())
      return problem_of(st, "the domain document");
    stored_documents_.insert(version->sha256);
  }
  if (auto st = ctx_.store.create_session(rec); !st.ok()) return problem_of(st, "the session");
  {
    std::lock_guard lock(mutex_);
    sessions_[rec.id] = s;
  }
  ctx_.stats.sessions_open++;
  return rec;
}

}  // namespace d4gr::server
