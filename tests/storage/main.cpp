// The storage tests' main: GoogleTest, plus the run's PostgreSQL server as a global
// environment — started once, only when a selected test needs it (a name ending in
// "/postgresql" or a suite named PostgreSQL*), and stopped at the end.
#include <gtest/gtest.h>

#include <string>

#include "postgres_server.hpp"

namespace {

using d4gr::storage::test::PostgresServer;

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
    d4gr::storage::test::set_postgres_server(&server_);
    // A failure here fails the run (and every PostgreSQL test says why).
    ASSERT_TRUE(server_.start()) << server_.error();
  }
  void TearDown() override {
    server_.stop();
    d4gr::storage::test::set_postgres_server(nullptr);
  }

 private:
  PostgresServer server_;
};

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  ::testing::AddGlobalTestEnvironment(new PostgresEnvironment);  // gtest owns it
  return RUN_ALL_TESTS();
}
