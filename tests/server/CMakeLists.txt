# Server integration tests: the real d4gr-server on 127.0.0.1, a real Beast client,
# on each storage backend (harness.hpp: D4GR_TEST_BACKEND).
# The harness (harness.hpp): the real server as a child process, Beast HTTP and
# WebSocket clients, and the backend the tests run on. Built once for every suite.
add_library(d4gr_server_harness STATIC harness.cpp)
target_link_libraries(d4gr_server_harness PUBLIC d4gr_test_support d4gr_api d4gr_engine Boost::headers Threads::Threads
                      GTest::gtest PRIVATE d4gr_warnings)
target_compile_definitions(d4gr_server_harness PUBLIC
  D4GR_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  D4GR_SERVER_BIN="$<TARGET_FILE:d4gr-server>"
  BOOST_ASIO_NO_DEPRECATED)
add_dependencies(d4gr_server_harness d4gr-server)
function(d4gr_server_test_executable name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE d4gr_server_harness GTest::gtest_main d4gr_warnings)
  if(D4GR_TSAN AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    target_compile_options(${name} PRIVATE -Wno-tsan)  # Asio's fences (see server/CMakeLists.txt)
  endif()
endfunction()
if(D4GR_TSAN AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(d4gr_server_harness PRIVATE -Wno-tsan)
endif()

d4gr_server_test_executable(server_tests server_test.cpp security_test.cpp backend_test.cpp)
# Two ctest entries, one per backend, like storage_tests: one process each, so the
# PostgreSQL run starts its private server once (initdb + start) for all the tests,
# each of which gets its own database. SQLite-only tests skip themselves there.
add_test(NAME server_tests.sqlite COMMAND server_tests)
add_test(NAME server_tests.postgresql COMMAND server_tests)
set_tests_properties(server_tests.sqlite PROPERTIES LABELS server TIMEOUT 900 ENVIRONMENT D4GR_TEST_BACKEND=sqlite)
set_tests_properties(server_tests.postgresql PROPERTIES LABELS server TIMEOUT 900 ENVIRONMENT D4GR_TEST_BACKEND=postgresql)

# server/src/request_target.cpp alone (it has no Beast dependency): request
# target decoding and static-file resolution.
add_executable(request_target_tests request_target_test.cpp ${PROJECT_SOURCE_DIR}/server/src/request_target.cpp)
target_include_directories(request_target_tests PRIVATE ${PROJECT_SOURCE_DIR}/server/src)
target_link_libraries(request_target_tests PRIVATE GTest::gtest_main d4gr_warnings)
gtest_discover_tests(request_target_tests DISCOVERY_TIMEOUT 60)

# Replicas on one PostgreSQL (started by the test, as the storage suite does).
d4gr_server_test_executable(replica_tests replica_test.cpp)
target_include_directories(replica_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)  # "postgres_server.hpp"
add_test(NAME replica_tests COMMAND replica_tests)
set_tests_properties(replica_tests PROPERTIES LABELS "server;postgresql" TIMEOUT 300)
