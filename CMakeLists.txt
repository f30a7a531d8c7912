cmake_minimum_required(VERSION 3.25)
project(d4gr VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(D4GR_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(D4GR_TSAN "Build with ThreadSanitizer" OFF)
option(D4GR_BUILD_BENCH "Build the Google Benchmark suites" ON)
option(D4GR_BUILD_TESTS "Build the GoogleTest suites and register the CTest tests" ON)
# libFuzzer targets (tests/fuzz, docs/fuzzing.md); needs clang. Every target is
# instrumented for coverage and built with ASan + UBSan, so a fuzz run checks
# the libraries, not only the harnesses.
option(D4GR_FUZZ "Build the libFuzzer targets fuzz_* (clang only)" OFF)

# Warnings for every project target; third-party headers are included as SYSTEM.
add_library(d4gr_warnings INTERFACE)
target_compile_options(d4gr_warnings INTERFACE -Wall -Wextra -Werror)
# GCC 12 at -O2/-O3 reports a false -Wrestrict inside libstdc++ for
# `"literal" + std::string` (GCC bug 105329); keep it from failing the build.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  target_compile_options(d4gr_warnings INTERFACE -Wno-restrict)
endif()

if(D4GR_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(D4GR_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "D4GR_FUZZ needs clang (cmake --preset fuzz sets CMAKE_CXX_COMPILER=clang++)")
  endif()
  # -O2 after the build type's flags: fast runs, assertions kept (Debug has no NDEBUG).
  add_compile_options(-O2 -g -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(D4GR_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

find_package(Threads REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(SQLite3 REQUIRED)
# libpq, the PostgreSQL client library (Debian: libpq-dev), for the PostgreSQL backend.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)
find_package(Boost 1.80 REQUIRED)
if(D4GR_BUILD_TESTS)
  find_package(GTest REQUIRED)
endif()

enable_testing()

add_subdirectory(engine)
add_subdirectory(api)
add_subdirectory(storage)
add_subdirectory(server)
add_subdirectory(tools)
if(D4GR_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(D4GR_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
if(D4GR_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
