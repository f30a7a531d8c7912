// The server tests' storage backend (harness.hpp: D4GR_TEST_BACKEND): the suite
// runs once on SQLite and once on PostgreSQL (tests/server/CMakeLists.txt). These
// check the plumbing itself: the backend is the one asked for, every
// server_process has a database of its own, and the operator commands work on it.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "harness.hpp"

namespace d4gr::test {
namespace {

TEST(ServerBackend, TheDatabaseIsOnTheBackendTheEnvironmentNames) {
  server_process srv;
  const char* env = std::getenv("D4GR_TEST_BACKEND");
  const bool pg = env != nullptr && std::string(env) == "postgresql";
  EXPECT_EQ(on_postgresql(), pg);
  if (pg) {
    EXPECT_EQ(srv.db().rfind("postgresql://", 0), 0u) << srv.db();
  } else {
    EXPECT_EQ(srv.db(), srv.dir() + "/d4gr.db");
  }
  const std::string tok = srv.create_token("admin");
  ASSERT_FALSE(tok.empty());
  ASSERT_TRUE(srv.start()) << srv.log();
  if (pg) {
    // Nothing was written beside the server: its store is the PostgreSQL database.
    EXPECT_FALSE(std::filesystem::exists(srv.dir() + "/d4gr.db"));
  }
  http_client c(srv.port());
  EXPECT_EQ(c.get("/readyz", "").status, 200);
  EXPECT_EQ(c.get("/v1/sessions", tok).status, 200);
  EXPECT_EQ(srv.terminate(), 0) << srv.log();
}

TEST(ServerBackend, EachServerProcessHasADatabaseOfItsOwn) {
  server_process a, b;
  EXPECT_NE(a.db(), b.db());
  const std::string ta = a.create_token("admin");
  const std::string tb = b.create_token("admin");
  ASSERT_TRUE(a.start()) << a.log();
  ASSERT_TRUE(b.start()) << b.log();
  http_client ca(a.port()), cb(b.port());
  auto created = ca.post("/v1/sessions", json{{"domain", "kitchen"}, {"policy", "htn"}, {"user_id", "u"}}, ta);
  ASSERT_EQ(created.status, 201) << created.body;
  const std::string id = created.json_body().value("id", "");
  EXPECT_EQ(cb.get("/v1/sessions/" + id, tb).status, 404) << "b sees a's session";
  EXPECT_EQ(cb.get("/v1/sessions", ta).status, 401) << "b accepts a's token";
  EXPECT_EQ(cb.get("/v1/sessions", tb).json_body()["sessions"].size(), 0u);
  EXPECT_EQ(a.terminate(), 0) << a.log();
  EXPECT_EQ(b.terminate(), 0) << b.log();
}

TEST(ServerBackend, TokenCommandsListAndRevokeOnTheDatabase) {
  server_process srv;
  const std::string secret = srv.create_token("caregiver", {"a", "b"});
  ASSERT_EQ(secret.rfind("d4gr_", 0), 0u) << secret;
  auto listed = run_command({D4GR_SERVER_BIN, "token", "list", "--db", srv.db()});
  ASSERT_EQ(listed.exit_code, 0);
  EXPECT_NE(listed.out.find("caregiver\ta,b\tactive"), std::string::npos) << listed.out;
  EXPECT_EQ(listed.out.find(secret), std::string::npos) << "the secret is never listed";
  const std::string id = listed.out.substr(0, listed.out.find('\t'));
  EXPECT_EQ(run_command({D4GR_SERVER_BIN, "token", "revoke", id, "--db", srv.db()}).exit_code, 0);
  listed = run_command({D4GR_SERVER_BIN, "token", "list", "--db", srv.db()});
  EXPECT_NE(listed.out.find("revoked"), std::string::npos) << listed.out;
  ASSERT_TRUE(srv.start()) << srv.log();
  http_client c(srv.port());
  EXPECT_EQ(c.get("/v1/sessions", secret).status, 401);
  EXPECT_EQ(srv.terminate(), 0) << srv.log();
}

// ServerTest.HealthEndpointsAreOpenAndMetricsArePrometheusText expects SQLite's "wal"
// there, so it runs on SQLite only (tests/server/CMakeLists.txt); this is its check on
// either backend.
TEST(ServerBackend, ReadyzNamesTheStoreAndTheMetricsAreThere) {
  server_process srv;
  ASSERT_TRUE(srv.start()) << srv.log();
  http_client c(srv.port());
  auto ready = c.get("/readyz", "");
  EXPECT_EQ(ready.status, 200);
  EXPECT_EQ(ready.json_body()["store"]["journal_mode"], on_postgresql() ? "postgresql" : "wal") << ready.body;
  auto m = c.get("/metrics", "");
  EXPECT_EQ(m.status, 200);
  for (const char* name : {"d4gr_http_requests_total", "d4gr_step_duration_seconds_bucket", "d4gr_sessions_open",
                           "d4gr_websocket_connections", "d4gr_sqlite_commit_seconds_bucket", "d4gr_store_writable 1"})
    EXPECT_NE(m.body.find(name), std::string::npos) << name;
  EXPECT_EQ(srv.terminate(), 0) << srv.log();
}

// ServerCli.TokenCreatePrintsOnlyTheTokenAndBackupWritesACopy covers `backup` on SQLite
// (and runs on SQLite only); its token part runs on both here.
TEST(ServerBackend, TokenCreatePrintsOnlyTheToken) {
  server_process srv;
  auto r = run_command({D4GR_SERVER_BIN, "token", "create", "--db", srv.db(), "--scope", "caregiver", "--user", "a",
                        "--user", "b"});
  EXPECT_EQ(r.exit_code, 0);
  ASSERT_FALSE(r.out.empty());
  ASSERT_EQ(r.out.back(), '\n');
  const std::string secret = r.out.substr(0, r.out.size() - 1);
  EXPECT_EQ(secret.find('\n'), std::string::npos);
  EXPECT_EQ(secret.rfind("d4gr_", 0), 0u);
  EXPECT_NE(run_command({D4GR_SERVER_BIN, "token", "create", "--db", srv.db(), "--scope", "device"}).exit_code, 0);
}

TEST(ServerBackend, BackupOfAPostgresqlDatabaseIsRefused) {
  if (!on_postgresql()) GTEST_SKIP() << "PostgreSQL only: on SQLite `backup` writes a copy (ServerCli)";
  server_process srv;
  ASSERT_FALSE(srv.create_token("admin").empty());
  auto b = run_command({D4GR_SERVER_BIN, "backup", srv.dir() + "/copy.db", "--db", srv.db()});
  EXPECT_EQ(b.exit_code, 2);  // "backup is for SQLite databases; on PostgreSQL use pg_dump"
  EXPECT_FALSE(std::filesystem::exists(srv.dir() + "/copy.db"));
}

}  // namespace
}  // namespace d4gr::test
