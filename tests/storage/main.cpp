// The storage tests' main: GoogleTest, plus the run's PostgreSQL server as a global
// environment — started once, only when a selected test needs it (a name ending in
// "/postgresql" or a suite named PostgreSQL*), and stopped at the end.
#include <gtest/gtest.h>

#include <string>

#include "support/postgres_server.hpp"

namespace {

using d4gr::test_support::PostgresServer;

bool wants_postgres() {
  const auto& unit = *::testing::UnitTest::GetInstance();
  for (int i = 0; i < unit.total_test_suite_count(); ++i) {
    const ::testing::TestSuite& suite = *unit.GetTestSuite(i);
    for (int j = 0; j < suite.total_test_count(); ++j) {
      const ::testing::TestInfo& test = *suite.GetTestInfo(j);
      if (!test.should_run()) continue;
      const std::string name = test.name();
      if (name.ends_with("/postgresql") || std::string(suite.name()).starts_with("PostgreSQL")) {
        return true;
      }
    }
  }
  return false;
}

class PostgresEnvironment final : public ::testing::Environment {
 public:
  void SetUp() override {
    if (!wants_postgres()) return;
    d4gr::test_support::set_postgres_server(&server_);
    // Not an assertion here: gtest would mark every test skipped. Each PostgreSQL test
    // fails instead, saying why (TestDatabase::location), and TearDown fails the run.
    started_ = server_.start();
    tried_ = true;
  }
  void TearDown() override {
    server_.stop();
    d4gr::test_support::set_postgres_server(nullptr);
    if (tried_ && !started_) ADD_FAILURE() << "the test PostgreSQL server did not start: " << server_.error();
  }

 private:
  PostgresServer server_;
  bool tried_ = false;
  bool started_ = false;
};

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  ::testing::AddGlobalTestEnvironment(new PostgresEnvironment);  // gtest owns it
  return RUN_ALL_TESTS();
}
