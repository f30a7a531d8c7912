# Benchmarks. Nothing is globbed: each target lists its own sources.

# d4gr-load: the server's load generator (issue 4): N WebSocket sessions, one
# sensor event per interval each; throughput and event -> decision latency.
add_executable(d4gr-load load.cpp)
target_link_libraries(d4gr-load PRIVATE d4gr_api d4gr_engine Boost::headers Threads::Threads nlohmann_json::nlohmann_json d4gr_warnings)

# engine benchmarks (lead)
add_executable(engine_bench recognition_bench.cpp)
target_link_libraries(engine_bench PRIVATE d4gr_api d4gr_engine benchmark::benchmark d4gr_warnings)
target_compile_definitions(engine_bench PRIVATE D4GR_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
