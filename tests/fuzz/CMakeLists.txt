# libFuzzer targets (docs/fuzzing.md): cmake --preset fuzz && cmake --build --preset fuzz.
# Each fuzz_<x> reads its seeds from corpus/<x>/; tests/fuzz/run.sh runs them
# for a bounded time. CTest runs every seed once (-runs=0), a regression check
# that needs no fuzzing time.
# Clang 14 (Debian 12) cannot capture a structured binding in a lambda (C++20
# P1091, clang >= 16); engine/src/recognizer.cpp does once. Until the source
# avoids it, the fuzz build compiles a copy with that one binding spelt out.
# When the pattern is gone the copy is identical and this block can go.
set(_recognizer ${PROJECT_SOURCE_DIR}/engine/src/recognizer.cpp)
file(READ ${_recognizer} _text)
string(REPLACE "auto [t, factor] = std::move(queue.front());"
               "auto front_ = std::move(queue.front()); auto& t = front_.first; const double factor = front_.second;"
               _patched "${_text}")
if(NOT _patched STREQUAL _text)
  set(_copy ${CMAKE_CURRENT_BINARY_DIR}/clang14/recognizer.cpp)
  file(WRITE ${_copy}.in "#line 1 \"${_recognizer}\"\n${_patched}")
  configure_file(${_copy}.in ${_copy} COPYONLY)  # rewritten only when it changes
  get_target_property(_sources d4gr_engine SOURCES)
  list(REMOVE_ITEM _sources ${_recognizer})
  set_property(TARGET d4gr_engine PROPERTY SOURCES ${_sources} ${_copy})
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${_recognizer})
endif()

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
