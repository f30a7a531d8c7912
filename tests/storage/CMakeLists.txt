# Storage tests: real SQLite files in per-test temporary directories, and a PostgreSQL
# server the tests start themselves (tests/support/postgres_server.hpp), one per run of the binary.
file(GLOB D4GR_STORAGE_TESTS CONFIGURE_DEPENDS *.cpp)
add_executable(storage_tests ${D4GR_STORAGE_TESTS})
target_link_libraries(storage_tests PRIVATE d4gr_test_support d4gr_storage GTest::gtest d4gr_warnings)
# Two ctest entries rather than one per test: every process that runs a PostgreSQL test
# pays for initdb + start (seconds), so all of them share one process and one server.
add_test(NAME storage_tests.sqlite COMMAND storage_tests "--gtest_filter=-*/postgresql:PostgreSQL*")
add_test(NAME storage_tests.postgresql COMMAND storage_tests "--gtest_filter=*/postgresql:PostgreSQL*")
set_tests_properties(storage_tests.sqlite storage_tests.postgresql PROPERTIES LABELS storage TIMEOUT 900)
