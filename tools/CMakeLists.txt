add_executable(d4gr-eval eval/main.cpp eval/report.cpp eval/trace.cpp)
target_link_libraries(d4gr-eval PRIVATE d4gr_api d4gr_engine d4gr_warnings)
target_compile_definitions(d4gr-eval PRIVATE D4GR_DEFAULT_DOMAINS="${PROJECT_SOURCE_DIR}/domains")
