# Shared by the test binaries: a private PostgreSQL server started by the tests
# (postgres_server.hpp), for storage_tests and for server_tests on PostgreSQL.
add_library(d4gr_test_support STATIC postgres_server.cpp)
target_include_directories(d4gr_test_support PUBLIC ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(d4gr_test_support PUBLIC d4gr_storage PRIVATE d4gr_warnings)
