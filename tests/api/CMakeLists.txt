# Tests of the JSON contract: domain and scenario documents, the event log
# codec (event_log_test.cpp) and whatever else lives in api/. One GoogleTest
# executable; every *.cpp here is part of it.
file(GLOB D4GR_API_TESTS CONFIGURE_DEPENDS *.cpp)
add_executable(api_tests ${D4GR_API_TESTS})
target_link_libraries(api_tests PRIVATE d4gr_api d4gr_engine GTest::gtest_main d4gr_warnings)
target_compile_definitions(api_tests PRIVATE D4GR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
gtest_discover_tests(api_tests DISCOVERY_TIMEOUT 60)
