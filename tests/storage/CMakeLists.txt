# Storage tests: real SQLite files in a per-test temporary directory.
file(GLOB D4GR_STORAGE_TESTS CONFIGURE_DEPENDS *.cpp)
add_executable(storage_tests ${D4GR_STORAGE_TESTS})
target_link_libraries(storage_tests PRIVATE d4gr_storage GTest::gtest_main d4gr_warnings)
gtest_discover_tests(storage_tests DISCOVERY_TIMEOUT 60)
