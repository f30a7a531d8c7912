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
  ctx_.on_lost = [this](const std::string& id) { forget(id); };
}

api::Result<std::shared_ptr<live_session>> session_manager::load(const storage::SessionRecord& rec) {
  // The exact document the session started with; by name only for sessions
  // older than pinned documents.
  std::shared_ptr<const Domain> domain;
  if (rec.domain_sha256) {
    auto text = ctx_.store.get_domain_document(*rec.domain_sha256);
    if (text) domain = domains_.pinned(*rec.domain_sha256, *text);
  } else {
    domain = domains_.find(rec.domain);
  }
  if (!domain) return api::Problem{api::errc::internal, "the domain \"" + rec.domain + "\" of session " + rec.id + " is not loaded"};
  auto s = std::make_shared<live_session>(ctx_, net::make_strand(ioc_), rec, domain);
  if (auto err = s->restore(ctx_.store.all_events(rec.id)))
    return api::Problem{api::errc::internal, "session " + rec.id + " cannot be restored: " + *err};
  return s;
}

namespace {
api::Problem ended_problem(const std::string& id) {
  return {api::errc::session_ended, "session " + id + " has ended; its history is at /v1/sessions/" + id + "/history"};
}
}  // namespace

void session_manager::adopt(const std::shared_ptr<live_session>& s) {
  {
    std::lock_guard lock(mutex_);
    sessions_[s->id()] = s;
  }
  ctx_.stats.sessions_open++;
}

std::size_t session_manager::restore_all(int threads) {
  // What this replica owned when it stopped (a restart with the same id takes it
  // back at once). Sessions of other or departed replicas are claimed on demand.
  // Sessions nobody owns (written before ownership, or released at a clean stop)
  // are claimed first, so no other replica can restore them too.
  auto records = ctx_.store.open_sessions();
  std::erase_if(records, [&](storage::SessionRecord& r) {
    if (ctx_.replica_id.empty() || r.owner_id == ctx_.replica_id) return false;
    if (r.owner_id) return true;
    if (!ctx_.store.claim_session(r.id, ctx_.replica_id).ok()) return true;
    r.owner_id = ctx_.replica_id;
    return false;
  });
  std::atomic<std::size_t> next{0}, restored{0};
  auto work = [&] {
    for (std::size_t i; (i = next++) < records.size();) {
      const auto& rec = records[i];
      auto s = load(rec);
      if (!s) {
        ctx_.log.error("cannot restore session", {{"session_id", rec.id}, {"error", s.problem().detail}});
        continue;
      }
      adopt(s.value());
      restored++;
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  return restored.load();
}

api::Result<session_manager::location> session_manager::locate(const storage::SessionRecord& rec) {
  if (auto s = find(rec.id)) return location{s, {}, {}};
  if (rec.status == storage::SessionStatus::ended)
    return ended_problem(rec.id);
  auto elsewhere = [&](const storage::SessionOwner& o) -> std::optional<location> {
    if (o.owner_id && *o.owner_id != ctx_.replica_id && o.owner_live && !o.owner_address.empty())
      return location{nullptr, o.owner_address, *o.owner_id};
    return std::nullopt;
  };
  auto owner = ctx_.store.session_owner(rec.id);
  if (!owner) return api::Problem{api::errc::session_not_found, "no session " + rec.id};
  if (auto l = elsewhere(*owner)) return *l;
  if (!ctx_.lease_fresh()) return lease_problem();
  std::lock_guard claim_lock(claim_mutex_);
  if (auto s = find(rec.id)) return location{s, {}, {}};
  const auto previous = owner->owner_id;
  if (auto st = ctx_.store.claim_session(rec.id, ctx_.replica_id); !st.ok()) {
    if (st == storage::errc::session_ended)
      return ended_problem(rec.id);
    if (st == storage::errc::not_owner) {
      // Someone else won the race for it: send the client there.
      if (auto again = ctx_.store.session_owner(rec.id))
        if (auto l = elsewhere(*again)) return *l;
      api::Problem p{api::errc::session_moved, "session " + rec.id + " is being taken over by another replica; retry"};
      p.retry_after = 1;
      return p;
    }
    return problem_of(st, "the session's owner");
  }
  auto fresh = ctx_.store.get_session(rec.id);
  if (!fresh) return api::Problem{api::errc::session_not_found, "no session " + rec.id};
  const auto t0 = std::chrono::steady_clock::now();
  auto s = load(*fresh);
  if (!s) {
    ctx_.log.error("cannot take over session", {{"session_id", rec.id}, {"error", s.problem().detail}});
    return s.problem();
  }
  adopt(s.value());
  ctx_.stats.sessions_claimed++;
  ctx_.log.info(previous && *previous != ctx_.replica_id ? "session taken over" : "session claimed",
                {{"session_id", rec.id},
                 {"from", previous ? nlohmann::json(*previous) : nlohmann::json(nullptr)},
                 {"last_seq", fresh->last_seq},
                 {"ms", std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count()}});
  return location{s.value(), {}, {}};
}

void session_manager::reconcile(bool all) {
  std::vector<std::shared_ptr<live_session>> lost;
  {
    // Both locks, and the owners read under them: a create or a claim in progress is
    // either wholly before this read (and listed) or wholly after this check.
    std::lock_guard create_lock(create_mutex_);
    std::lock_guard claim_lock(claim_mutex_);
    std::set<std::string> mine;
    if (!all) {
      const auto owned = ctx_.store.owned_sessions(ctx_.replica_id);
      mine.insert(owned.begin(), owned.end());
    }
    std::lock_guard lock(mutex_);
    for (const auto& [id, s] : sessions_)
      if (!mine.count(id)) lost.push_back(s);
  }
  for (auto& s : lost) s->relinquish(all ? "another process registered this replica id" : "the database names another owner");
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
  if (!ctx_.replica_id.empty()) rec.owner_id = ctx_.replica_id;  // the creator owns it
  if (!ctx_.lease_fresh()) return lease_problem();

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
  adopt(s);
  return rec;
}

}  // namespace d4gr::server
