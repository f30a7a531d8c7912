# libFuzzer targets (docs/fuzzing.md): cmake --preset fuzz && cmake --build --preset fuzz.
# Each fuzz_<x> reads its seeds from corpus/<x>/; tests/fuzz/run.sh runs them
# for a bounded time. CTest runs every seed once (-runs=0), a regression check
# that needs no fuzzing time.
function(d4gr_fuzz_target name)
  add_executable(${name} ${name}.cpp ${ARGN})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE d4gr_api d4gr_engine d4gr_warnings)
  target_compile_definitions(${name} PRIVATE D4GR_DEFAULT_DOMAINS="${PROJECT_SOURCE_DIR}/domains")
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  add_test(NAME ${name}_seeds COMMAND ${name} -runs=0 ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  set_tests_properties(${name}_seeds PROPERTIES LABELS fuzz TIMEOUT 300)
endfunction()

d4gr_fuzz_target(fuzz_rest_bodies)
d4gr_fuzz_target(fuzz_ws_frames)
d4gr_fuzz_target(fuzz_domain_documents)
d4gr_fuzz_target(fuzz_scenario_documents)
# The request target decoding has no Beast dependency: its one source file is
# compiled in (the server library would pull in Beast and SQLite).
d4gr_fuzz_target(fuzz_request_target ${PROJECT_SOURCE_DIR}/server/src/request_target.cpp)
target_include_directories(fuzz_request_target PRIVATE ${PROJECT_SOURCE_DIR}/server/src)
