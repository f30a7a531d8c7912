// The PostgreSQL backend: one write connection (the Writer's, group commit in READ
// COMMITTED with a row lock on the session), a small pool of read connections, the
// same schema versions as SQLite. See store.hpp for the guarantees.
#include <algorithm>
#include <condition_variable>
#include <map>
#include <mutex>
#include <set>
#include <utility>

#include "backend.hpp"
#include "d4gr/storage/postgres.hpp"
#include "d4gr/storage/schema.hpp"

namespace d4gr::storage::detail {

namespace {

const std::string session_select = std::string("SELECT ") + session_columns + " FROM sessions";

SessionRecord read_session(const PgResult& r, int row) {
  SessionRecord s;
  s.id = r.text(row, 0);
  s.user_id = r.text(row, 1);
  s.domain = r.text(row, 2);
  s.policy = r.text(row, 3);
  s.seed = r.int64(row, 4);
  s.sensor_reliability = r.optional_real(row, 5);
  s.status = parse_session_status(r.text(row, 6)).value_or(SessionStatus::open);
  s.created_at_ms = r.int64(row, 7);
  s.ended_at_ms = r.optional_int64(row, 8);
  s.last_seq = r.int64(row, 9);
  s.config = r.text(row, 10);
  s.domain_sha256 = r.optional_text(row, 11);
  s.owner_id = r.optional_text(row, 12);
  return s;
}

// The database's clock in milliseconds since the Unix epoch: leases are compared on it.
#define D4GR_PG_NOW_MS "(extract(epoch from clock_timestamp()) * 1000)::bigint"

ReplicaRecord read_replica(const PgResult& r, int row) {
  ReplicaRecord x;
  x.id = r.text(row, 0);
  x.address = r.text(row, 1);
  x.instance = r.text(row, 2);
  x.started_at_ms = r.int64(row, 3);
  x.heartbeat_at_ms = r.int64(row, 4);
  x.lease_until_ms = r.int64(row, 5);
  x.live = r.boolean(row, 6);
  return x;
}

std::vector<SessionRecord> read_sessions(const PgResult& r) {
  std::vector<SessionRecord> out;
  out.reserve(static_cast<std::size_t>(r.rows()));
  for (int i = 0; i < r.rows(); ++i) out.push_back(read_session(r, i));
  return out;
}

std::vector<EventRecord> read_events(const PgResult& r) {
  std::vector<EventRecord> out;
  out.reserve(static_cast<std::size_t>(r.rows()));
  for (int i = 0; i < r.rows(); ++i) {
    out.push_back(EventRecord{r.int64(i, 0), r.int64(i, 1), r.text(i, 2), r.text(i, 3)});
  }
  return out;
}

TokenRecord read_token(const PgResult& r, int row) {
  TokenRecord t;
  t.id = r.text(row, 0);
  t.hash = r.text(row, 1);
  t.scope = parse_token_scope(r.text(row, 2)).value_or(TokenScope::device);
  t.created_at_ms = r.int64(row, 3);
  t.revoked_at_ms = r.optional_int64(row, 4);
  t.label = r.text(row, 5);
  return t;
}

// Session settings of every connection, applied after each (re)connect. set_config takes
// parameters, SET does not.
void configure_reader(PgConnection& db) {
  db.query("SELECT set_config('default_transaction_read_only', 'on', false)");
}

void configure_writer(PgConnection& db, std::chrono::milliseconds lock_timeout) {
  db.query("SELECT set_config('lock_timeout', $1, false)",
           PgParams{}.text(std::to_string(std::max<std::int64_t>(lock_timeout.count(), 0)) + "ms"));
  // COMMIT must mean flushed: a server (or role) configured synchronous_commit=off would
  // acknowledge before the WAL reaches the disk. Anything else (on, local, remote_*) is
  // at least a local flush and is kept.
  if (db.query_text("SHOW synchronous_commit") == "off") {
    db.query("SELECT set_config('synchronous_commit', 'on', false)");
  }
}

// Why a connected server does not take writes, or nullopt when it does.
std::optional<std::string> read_only_reason(PgConnection& db) {
  const PgResult r = db.query(
      "SELECT pg_is_in_recovery(), current_setting('default_transaction_read_only') = 'on'");
  if (r.boolean(0, 0)) return "PostgreSQL server is a standby (in recovery)";
  if (r.boolean(0, 1)) return "PostgreSQL default_transaction_read_only is on";
  return std::nullopt;
}

// The writer's connection. Every group is BEGIN ISOLATION LEVEL READ COMMITTED, a
// savepoint per request, COMMIT; the session row is locked (FOR UPDATE) before its seq
// is checked, so two processes appending to one session serialise and the second sees
// the first's last_seq (bad_sequence) — and PRIMARY KEY (session_id, seq) still guards.
class PgWriteConnection final : public WriteConnection {
 public:
  PgWriteConnection(PgConnection db, std::chrono::milliseconds lock_timeout)
      : db_(std::move(db)), lock_timeout_(lock_timeout) {}

  PgConnection& db() noexcept { return db_; }

  // A connection the server closed while idle (a restart, a failover) is replaced before
  // anything is sent on it: nothing can be lost, so nobody needs to see a failure.
  void ensure() {
    if (db_.alive()) return;
    db_.reconnect();
    configure_writer(db_, lock_timeout_);
  }

  void begin() override {
    ensure();
    try {
      db_.exec("BEGIN ISOLATION LEVEL READ COMMITTED");
    } catch (const StorageError&) {
      if (db_.connected()) throw;
      // Dead after all (its end had not arrived yet): BEGIN has no effect, so a fresh
      // connection may simply try again.
      db_.reconnect();
      configure_writer(db_, lock_timeout_);
      db_.exec("BEGIN ISOLATION LEVEL READ COMMITTED");
    }
  }

  void commit() override { db_.commit(); }

  void settle() noexcept override {
    if (!db_.connected() || !db_.in_transaction()) return;
    try {
      db_.exec("ROLLBACK");
    } catch (const StorageError&) {
      // The connection is gone; the server rolls back whatever it had.
    }
  }

  Status apply_in_savepoint(const AppendRequest& request) override {
    db_.exec("SAVEPOINT append_request");
    Status status;
    try {
      status = apply(request);
    } catch (const StorageError& error) {
      if (!db_.connected()) throw;  // the transaction went with the connection
      status = error.sqlstate() == "23505"
                   ? Status{errc::bad_sequence, "session '" + request.session_id +
                                                    "': a seq of this request is already in the "
                                                    "log (" + error.what() + ")"}
                   : error.to_write_status();
    }
    if (status.ok()) {
      db_.exec("RELEASE SAVEPOINT append_request");
    } else {
      db_.exec("ROLLBACK TO SAVEPOINT append_request; RELEASE SAVEPOINT append_request");
    }
    return status;
  }

  void probe() override {
    ensure();
    if (auto why = read_only_reason(db_)) {
      throw StorageError::postgres(errc::unavailable, "25006", "still read-only: " + *why);
    }
    PgTransaction tx(db_);
    db_.query(
        "INSERT INTO write_probe (id, writes) VALUES (1, 1) "
        "ON CONFLICT (id) DO UPDATE SET writes = write_probe.writes + 1");
    tx.commit();
  }

 private:
  Status apply(const AppendRequest& request) {
    const PgResult session = db_.query(
        "SELECT status, last_seq, owner_id FROM sessions WHERE id = $1 FOR UPDATE",
        PgParams{}.text(request.session_id));
    if (session.rows() == 0) {
      return {errc::not_found, "unknown session '" + request.session_id + "'"};
    }
    if (session.text(0, 0) != "open") {
      return {errc::session_ended, "session '" + request.session_id + "' is ended"};
    }
    // The fence, under the row lock a takeover's UPDATE also needs.
    if (request.owner_id && session.optional_text(0, 2) != request.owner_id) {
      return {errc::not_owner, "session '" + request.session_id + "' is not owned by replica '" +
                                   *request.owner_id + "'"};
    }
    const std::int64_t last_seq = session.int64(0, 1);
    if (!request.events.empty() && request.events.front().seq != last_seq + 1) {
      return {errc::bad_sequence, "session '" + request.session_id + "': expected seq " +
                                      std::to_string(last_seq + 1) + ", got " +
                                      std::to_string(request.events.front().seq)};
    }
    for (const EventRecord& event : request.events) {
      db_.query(
          "INSERT INTO events (session_id, seq, time_ms, kind, payload) VALUES ($1, $2, $3, $4, $5)",
          PgParams{}.text(request.session_id).int64(event.seq).int64(event.time_ms).text(event.kind).text(
              event.payload));
    }
    const std::int64_t new_last = request.events.empty() ? last_seq : request.events.back().seq;
    if (request.end_at_ms) {
      db_.query("UPDATE sessions SET last_seq = $2, status = 'ended', ended_at_ms = $3 WHERE id = $1",
                PgParams{}.text(request.session_id).int64(new_last).int64(*request.end_at_ms));
    } else {
      db_.query("UPDATE sessions SET last_seq = $2 WHERE id = $1",
                PgParams{}.text(request.session_id).int64(new_last));
    }
    return {};
  }

  PgConnection db_;
  std::chrono::milliseconds lock_timeout_;
};

// Read connections, checked out one at a time (as ReaderPool does for SQLite). A
// connection found dead on checkout is reconnected; while the server is unreachable a
// read throws StorageError (unavailable) and the connection is retried next time.
class PgReaderPool {
 public:
  class Lease {
   public:
    Lease(PgReaderPool& pool, std::unique_ptr<PgConnection> db) noexcept
        : pool_(&pool), db_(std::move(db)) {}
    ~Lease() {
      if (db_) pool_->give_back(std::move(db_));
    }
    Lease(Lease&& other) noexcept : pool_(other.pool_), db_(std::move(other.db_)) {}
    Lease& operator=(Lease&&) = delete;
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;
    PgConnection& db() const noexcept { return *db_; }

   private:
    PgReaderPool* pool_;
    std::unique_ptr<PgConnection> db_;
  };

  PgReaderPool(const std::string& url, std::size_t size) {
    size = std::max<std::size_t>(size, 1);
    for (std::size_t i = 0; i < size; ++i) {
      auto db = std::make_unique<PgConnection>(url);
      configure_reader(*db);
      idle_.push_back(std::move(db));
    }
  }

  // Runs the read `f(PgConnection&)` on a pooled connection. Reads have no effect, so one
  // that failed because its connection turned out dead runs once more on a fresh one.
  template <class F>
  decltype(auto) run(F&& f) {
    Lease lease = acquire();
    try {
      return f(lease.db());
    } catch (const StorageError&) {
      if (lease.db().connected()) throw;
      lease.db().reconnect();
      configure_reader(lease.db());
      return f(lease.db());
    }
  }

  Lease acquire() {
    std::unique_ptr<PgConnection> db;
    {
      std::unique_lock lock(mutex_);
      available_.wait(lock, [this] { return !idle_.empty(); });
      db = std::move(idle_.back());
      idle_.pop_back();
    }
    Lease lease(*this, std::move(db));  // goes back to the pool even if reconnecting throws
    if (!lease.db().alive()) {
      lease.db().reconnect();
      configure_reader(lease.db());
    }
    return lease;
  }

 private:
  void give_back(std::unique_ptr<PgConnection> db) {
    {
      std::lock_guard lock(mutex_);
      idle_.push_back(std::move(db));
    }
    available_.notify_one();
  }

  std::mutex mutex_;
  std::condition_variable available_;
  std::vector<std::unique_ptr<PgConnection>> idle_;
};

class PostgresBackend final : public Backend {
 public:
  PostgresBackend(const std::string& url, const StoreOptions& options, PgConnection db,
                  std::optional<std::string> read_only, StoreInfo info)
      : PostgresBackend(url, options,
                        std::make_unique<PgWriteConnection>(std::move(db), options.busy_timeout),
                        std::move(read_only), std::move(info)) {}
  ~PostgresBackend() override { writer_.stop(); }

  Status create_session(const SessionRecord& session) override {
    return writer_.write([&]() -> Status {
      conn_->ensure();
      try {
        conn_->db().query(
            "INSERT INTO sessions (id, user_id, domain, policy, seed, sensor_reliability, status, "
            "created_at_ms, ended_at_ms, last_seq, config, domain_sha256, owner_id) "
            "VALUES ($1, $2, $3, $4, $5, $6, 'open', $7, NULL, 0, $8, $9, $10)",
            PgParams{}
                .text(session.id)
                .text(session.user_id)
                .text(session.domain)
                .text(session.policy)
                .int64(session.seed)
                .optional_real(session.sensor_reliability)
                .int64(session.created_at_ms)
                .text(session.config)
                .optional_text(session.domain_sha256)
                .optional_text(session.owner_id));
        return {};
      } catch (const StorageError& error) {
        if (error.code() == errc::already_exists) {
          return {errc::already_exists, "session '" + session.id + "' already exists"};
        }
        if (error.code() == errc::not_found) {  // the domain_sha256 foreign key
          return {errc::not_found, "domain document " + session.domain_sha256.value_or("") +
                                       " is not stored (put_domain_document first)"};
        }
        throw;
      }
    });
  }

  Status end_session(const std::string& id, std::int64_t ended_at_ms) override {
    return writer_.write([&]() -> Status {
      conn_->ensure();
      PgConnection& db = conn_->db();
      const PgResult updated = db.query(
          "UPDATE sessions SET status = 'ended', ended_at_ms = $2 WHERE id = $1 AND status = 'open'",
          PgParams{}.text(id).int64(ended_at_ms));
      if (updated.affected() == 1) return {};
      if (db.query("SELECT 1 FROM sessions WHERE id = $1", PgParams{}.text(id)).rows() > 0) {
        return {errc::session_ended, "session '" + id + "' is already ended"};
      }
      return {errc::not_found, "unknown session '" + id + "'"};
    });
  }

  std::optional<SessionRecord> get_session(const std::string& id) override {
    return readers_.run([&](PgConnection& db) -> std::optional<SessionRecord> {
      const PgResult r = db.query(session_select + " WHERE id = $1", PgParams{}.text(id));
      if (r.rows() == 0) return std::nullopt;
      return read_session(r, 0);
    });
  }

  std::vector<SessionRecord> list_sessions(const SessionFilter& filter) override {
    // Placeholders only: the SQL text varies with the number of users, never with values.
    std::string sql = session_select;
    PgParams params;
    std::vector<std::string> conditions;
    int next = 1;
    if (filter.user_ids) {
      std::string in = "user_id IN (";
      for (std::size_t i = 0; i < filter.user_ids->size(); ++i) {
        in += (i == 0 ? "$" : ", $") + std::to_string(next++);
      }
      conditions.push_back(in + ")");
      for (const std::string& user : *filter.user_ids) params.text(user);
    }
    if (filter.status) {
      conditions.push_back("status = $" + std::to_string(next++));
      params.text(to_string(*filter.status));
    }
    for (std::size_t i = 0; i < conditions.size(); ++i) {
      sql += (i == 0 ? " WHERE " : " AND ") + conditions[i];
    }
    sql += " ORDER BY created_at_ms, id LIMIT $" + std::to_string(next) + " OFFSET $" +
           std::to_string(next + 1);
    params.int64(filter.limit).int64(filter.offset);
    return readers_.run([&](PgConnection& db) { return read_sessions(db.query_once(sql, params)); });
  }

  std::int64_t count_open_sessions_for_user(const std::string& user_id) override {
    return readers_.run([&](PgConnection& db) {
      return db.query("SELECT count(*) FROM sessions WHERE user_id = $1 AND status = 'open'",
                      PgParams{}.text(user_id))
          .int64(0, 0);
    });
  }

  std::vector<SessionRecord> open_sessions() override {
    return readers_.run([&](PgConnection& db) {
      return read_sessions(db.query(session_select + " WHERE status = 'open' ORDER BY created_at_ms, id"));
    });
  }

  Writer& writer() override { return writer_; }

  std::vector<EventRecord> history(const std::string& session_id, std::int64_t after_seq,
                                   std::int64_t limit) override {
    return readers_.run([&](PgConnection& db) {
      return read_events(db.query(
          "SELECT seq, time_ms, kind, payload FROM events "
          "WHERE session_id = $1 AND seq > $2 ORDER BY seq LIMIT $3",
          PgParams{}.text(session_id).int64(after_seq).int64(limit)));
    });
  }

  std::vector<EventRecord> all_events(const std::string& session_id) override {
    return readers_.run([&](PgConnection& db) {
      return read_events(db.query(
          "SELECT seq, time_ms, kind, payload FROM events WHERE session_id = $1 ORDER BY seq",
          PgParams{}.text(session_id)));
    });
  }

  Status create_token(const TokenRecord& token, const std::set<std::string>& users) override {
    return writer_.write([&]() -> Status {
      conn_->ensure();
      PgConnection& db = conn_->db();
      try {
        PgTransaction tx(db);
        db.query(
            "INSERT INTO tokens (id, hash, scope, created_at_ms, revoked_at_ms, label) "
            "VALUES ($1, $2, $3, $4, $5, $6)",
            PgParams{}
                .text(token.id)
                .text(token.hash)
                .text(to_string(token.scope))
                .int64(token.created_at_ms)
                .optional_int64(token.revoked_at_ms)
                .text(token.label));
        for (const std::string& user : users) {
          db.query("INSERT INTO token_users (token_id, user_id) VALUES ($1, $2)",
                   PgParams{}.text(token.id).text(user));
        }
        tx.commit();
        return {};
      } catch (const StorageError& error) {
        if (error.code() == errc::already_exists) {
          return {errc::already_exists, "a token with id '" + token.id + "' or this hash exists"};
        }
        throw;
      }
    });
  }

  std::optional<TokenRecord> find_token_by_hash(const std::string& hash) override {
    return readers_.run([&](PgConnection& db) -> std::optional<TokenRecord> {
      // The token and its users from one snapshot.
      PgTransaction snapshot(db, "BEGIN ISOLATION LEVEL REPEATABLE READ, READ ONLY");
      const PgResult r = db.query(
          "SELECT id, hash, scope, created_at_ms, revoked_at_ms, label FROM tokens WHERE hash = $1",
          PgParams{}.text(hash));
      if (r.rows() == 0) return std::nullopt;
      TokenRecord token = read_token(r, 0);
      const PgResult users = db.query(
          "SELECT user_id FROM token_users WHERE token_id = $1 ORDER BY user_id", PgParams{}.text(token.id));
      for (int i = 0; i < users.rows(); ++i) token.user_ids.push_back(users.text(i, 0));
      snapshot.commit();
      return token;
    });
  }

  std::vector<TokenRecord> list_tokens() override {
    return readers_.run([&](PgConnection& db) {
      PgTransaction snapshot(db, "BEGIN ISOLATION LEVEL REPEATABLE READ, READ ONLY");
      std::vector<TokenRecord> out;
      std::map<std::string, std::size_t> index;
      const PgResult tokens = db.query(
          "SELECT id, hash, scope, created_at_ms, revoked_at_ms, label FROM tokens "
          "ORDER BY created_at_ms, id");
      for (int i = 0; i < tokens.rows(); ++i) {
        index.emplace(tokens.text(i, 0), out.size());
        out.push_back(read_token(tokens, i));
      }
      const PgResult users =
          db.query("SELECT token_id, user_id FROM token_users ORDER BY token_id, user_id");
      for (int i = 0; i < users.rows(); ++i) {
        if (auto it = index.find(users.text(i, 0)); it != index.end()) {
          out[it->second].user_ids.push_back(users.text(i, 1));
        }
      }
      snapshot.commit();
      return out;
    });
  }

  Status revoke_token(const std::string& id, std::int64_t revoked_at_ms) override {
    return writer_.write([&]() -> Status {
      conn_->ensure();
      PgConnection& db = conn_->db();
      const PgResult updated = db.query(
          "UPDATE tokens SET revoked_at_ms = $2 WHERE id = $1 AND revoked_at_ms IS NULL",
          PgParams{}.text(id).int64(revoked_at_ms));
      if (updated.affected() == 1) return {};
      if (db.query("SELECT 1 FROM tokens WHERE id = $1", PgParams{}.text(id)).rows() > 0) {
        return {};  // already revoked: keep the first time
      }
      return {errc::not_found, "unknown token '" + id + "'"};
    });
  }

  Status put_domain_document(const std::string& name, const std::string& sha256,
                             const std::string& document, std::int64_t created_at_ms) override {
    return writer_.write([&]() -> Status {
      conn_->ensure();
      conn_->db().query(
          "INSERT INTO domain_documents (sha256, name, document, created_at_ms) "
          "VALUES ($1, $2, $3, $4) ON CONFLICT (sha256) DO NOTHING",
          PgParams{}.text(sha256).text(name).text(document).int64(created_at_ms));
      return {};
    });
  }

  std::optional<std::string> get_domain_document(const std::string& sha256) override {
    return readers_.run([&](PgConnection& db) -> std::optional<std::string> {
      const PgResult r =
          db.query("SELECT document FROM domain_documents WHERE sha256 = $1", PgParams{}.text(sha256));
      if (r.rows() == 0) return std::nullopt;
      return r.text(0, 0);
    });
  }

  // ---- replicas and ownership ----

  Status register_replica(const ReplicaRecord& replica, std::int64_t lease_ms) override {
    return writer_.write([&]() -> Status {
      conn_->ensure();
      conn_->db().query(
          "INSERT INTO replicas (id, address, instance, started_at_ms, heartbeat_at_ms, lease_until_ms) "
          "VALUES ($1, $2, $3, $4, " D4GR_PG_NOW_MS ", " D4GR_PG_NOW_MS " + $5) "
          "ON CONFLICT (id) DO UPDATE SET address = excluded.address, instance = excluded.instance, "
          "started_at_ms = excluded.started_at_ms, heartbeat_at_ms = excluded.heartbeat_at_ms, "
          "lease_until_ms = excluded.lease_until_ms",
          PgParams{}
              .text(replica.id)
              .text(replica.address)
              .text(replica.instance)
              .int64(replica.started_at_ms)
              .int64(lease_ms));
      return {};
    });
  }

  Status renew_replica(const std::string& id, const std::string& instance, std::int64_t lease_ms) override {
    return writer_.write([&]() -> Status {
      conn_->ensure();
      PgConnection& db = conn_->db();
      const PgResult updated = db.query(
          "UPDATE replicas SET heartbeat_at_ms = " D4GR_PG_NOW_MS ", lease_until_ms = " D4GR_PG_NOW_MS
          " + $3 WHERE id = $1 AND instance = $2",
          PgParams{}.text(id).text(instance).int64(lease_ms));
      if (updated.affected() == 1) return {};
      if (db.query("SELECT 1 FROM replicas WHERE id = $1", PgParams{}.text(id)).rows() > 0)
        return {errc::not_owner, "replica '" + id + "' was registered by another process"};
      return {errc::not_found, "replica '" + id + "' is not registered"};
    });
  }

  Status retire_replica(const std::string& id, const std::string& instance) override {
    return writer_.write([&]() -> Status {
      conn_->ensure();
      PgConnection& db = conn_->db();
      PgTransaction tx(db);
      if (db.query("SELECT 1 FROM replicas WHERE id = $1 AND instance = $2 FOR UPDATE",
                   PgParams{}.text(id).text(instance))
              .rows() == 0)
        return {errc::not_owner, "replica '" + id + "' is registered by another process"};
      db.query("UPDATE sessions SET owner_id = NULL WHERE owner_id = $1 AND status = 'open'", PgParams{}.text(id));
      db.query("UPDATE replicas SET lease_until_ms = " D4GR_PG_NOW_MS " WHERE id = $1", PgParams{}.text(id));
      tx.commit();
      return {};
    });
  }

  std::vector<ReplicaRecord> replicas() override {
    return readers_.run([&](PgConnection& db) {
      const PgResult r = db.query(
          "SELECT id, address, instance, started_at_ms, heartbeat_at_ms, lease_until_ms, "
          "lease_until_ms > " D4GR_PG_NOW_MS " FROM replicas ORDER BY id");
      std::vector<ReplicaRecord> out;
      for (int i = 0; i < r.rows(); ++i) out.push_back(read_replica(r, i));
      return out;
    });
  }

  std::optional<SessionOwner> session_owner(const std::string& id) override {
    return readers_.run([&](PgConnection& db) -> std::optional<SessionOwner> {
      const PgResult r = db.query(
          "SELECT s.status, s.owner_id, coalesce(r.address, ''), coalesce(r.lease_until_ms > " D4GR_PG_NOW_MS
          ", false) FROM sessions s LEFT JOIN replicas r ON r.id = s.owner_id WHERE s.id = $1",
          PgParams{}.text(id));
      if (r.rows() == 0) return std::nullopt;
      SessionOwner o;
      o.status = parse_session_status(r.text(0, 0)).value_or(SessionStatus::open);
      o.owner_id = r.optional_text(0, 1);
      o.owner_address = r.text(0, 2);
      o.owner_live = r.boolean(0, 3);
      return o;
    });
  }

  Status claim_session(const std::string& id, const std::string& replica_id) override {
    return writer_.write([&]() -> Status {
      conn_->ensure();
      PgConnection& db = conn_->db();
      // One statement under the row lock: of two replicas racing for an orphan exactly one
      // wins, and an append of the old owner in flight commits before it or is fenced after.
      const PgResult claimed = db.query(
          "UPDATE sessions SET owner_id = $2 WHERE id = $1 AND status = 'open' AND "
          "(owner_id IS NULL OR owner_id = $2 OR NOT EXISTS (SELECT 1 FROM replicas r "
          "WHERE r.id = sessions.owner_id AND r.lease_until_ms > " D4GR_PG_NOW_MS "))",
          PgParams{}.text(id).text(replica_id));
      if (claimed.affected() == 1) return {};
      const PgResult why = db.query("SELECT status, owner_id FROM sessions WHERE id = $1", PgParams{}.text(id));
      if (why.rows() == 0) return {errc::not_found, "unknown session '" + id + "'"};
      if (why.text(0, 0) != "open") return {errc::session_ended, "session '" + id + "' is ended"};
      return {errc::not_owner, "session '" + id + "' is owned by live replica '" +
                                   why.optional_text(0, 1).value_or("") + "'"};
    });
  }

  std::vector<std::string> owned_sessions(const std::string& replica_id) override {
    return readers_.run([&](PgConnection& db) {
      const PgResult r = db.query(
          "SELECT id FROM sessions WHERE owner_id = $1 AND status = 'open' ORDER BY id", PgParams{}.text(replica_id));
      std::vector<std::string> out;
      for (int i = 0; i < r.rows(); ++i) out.push_back(r.text(i, 0));
      return out;
    });
  }

  Status backup_to(const std::string&) override {
    return {errc::not_supported,
            "backup_to is SQLite's; back a PostgreSQL database up with pg_dump or pg_basebackup"};
  }

  Status checkpoint() override { return {}; }  // PostgreSQL checkpoints by itself

  StoreInfo info() override {
    return writer_.exclusive([this]() {
      try {
        conn_->ensure();
        PgConnection& db = conn_->db();
        StoreInfo fresh = info_;
        fresh.schema_version = schema_version(db);
        fresh.synchronous = durable_settings(db) ? 2 : 0;
        fresh.busy_timeout_ms = std::stoll(db.query_text(
            "SELECT setting FROM pg_settings WHERE name = 'lock_timeout'"));
        fresh.server_version = db.server_version();
        info_ = fresh;
      } catch (const std::exception&) {
        // Unreachable now (or an unexpected answer): what was true when it last answered;
        // health() says the rest.
      }
      return info_;
    });
  }

  void stop() override { writer_.stop(); }

  // fsync on, and synchronous_commit not off, on this connection.
  static bool durable_settings(PgConnection& db) {
    return db.query_text("SHOW fsync") == "on" && db.query_text("SHOW synchronous_commit") != "off";
  }

 private:
  PostgresBackend(const std::string& url, const StoreOptions& options,
                  std::unique_ptr<PgWriteConnection> connection, std::optional<std::string> read_only,
                  StoreInfo info)
      : readers_(url, options.reader_connections),
        conn_(connection.get()),
        writer_(std::move(connection),
                WriterOptions{options.queue_capacity, options.max_batch, options.probe_interval},
                std::move(read_only)),
        info_(std::move(info)) {}

  PgReaderPool readers_;
  PgWriteConnection* conn_;  // owned by writer_; used under writer_.write / exclusive
  Writer writer_;
  StoreInfo info_;  // guarded by the writer's connection lock (exclusive)
};

}  // namespace

std::unique_ptr<Backend> open_postgres(const std::string& url, const StoreOptions& options) {
  PgConnection db(url);
  configure_writer(db, options.busy_timeout);
  const std::string shown = redact_postgres_url(url);

  std::optional<std::string> read_only = read_only_reason(db);
  const int found = schema_version(db);
  if (found > latest_schema_version()) migrate(db);  // throws schema_too_new
  if (read_only) {
    if (found < latest_schema_version()) {
      throw StorageError::postgres(
          errc::unavailable, "25006",
          "database '" + shown + "' is read-only (" + *read_only +
              ") and needs schema migrations from version " + std::to_string(found) + " to " +
              std::to_string(latest_schema_version()) +
              ", which cannot be applied; open it on the primary first");
    }
    read_only = "database is read-only: " + *read_only + "; retrying";
  } else {
    migrate(db);
  }

  StoreInfo info;
  info.backend = "postgresql";
  info.path = shown;
  info.schema_version = schema_version(db);
  info.journal_mode = "postgresql";
  info.synchronous = PostgresBackend::durable_settings(db) ? 2 : 0;
  info.foreign_keys = true;
  info.busy_timeout_ms = options.busy_timeout.count();
  info.server_version = db.server_version();
  return std::make_unique<PostgresBackend>(url, options, std::move(db), std::move(read_only),
                                           std::move(info));
}

}  // namespace d4gr::storage::detail
