# Tests mirror the source tree: one GoogleTest executable per room.
include(GoogleTest)
set(D4GR_SOURCE_DIR ${PROJECT_SOURCE_DIR})
add_subdirectory(support)
add_subdirectory(engine)
add_subdirectory(api)
add_subdirectory(storage)
add_subdirectory(server)

# Outside C++: the web client end to end (headless Chromium), the Dockerfile
# (static checks, its command run outside a container), and two replicas
# behind nginx. They skip (77) when chromium or nginx is missing.
if(TARGET d4gr-server)
  add_test(NAME web_e2e COMMAND ${PROJECT_SOURCE_DIR}/tests/web/run.sh $<TARGET_FILE:d4gr-server>)
  set_tests_properties(web_e2e PROPERTIES LABELS web SKIP_RETURN_CODE 77 TIMEOUT 900 RESOURCE_LOCK d4gr_web)
  add_test(NAME docker_static COMMAND ${PROJECT_SOURCE_DIR}/tests/docker/check.sh $<TARGET_FILE:d4gr-server>)
  set_tests_properties(docker_static PROPERTIES LABELS docker TIMEOUT 300 RESOURCE_LOCK d4gr_web)
  add_test(NAME deploy_nginx COMMAND ${PROJECT_SOURCE_DIR}/deploy/test.sh $<TARGET_FILE:d4gr-server>)
  set_tests_properties(deploy_nginx PROPERTIES LABELS deploy SKIP_RETURN_CODE 77 TIMEOUT 300 RESOURCE_LOCK d4gr_web)
endif()

# The research CLI's argument errors exit with code 2.
add_test(NAME eval_cli_errors COMMAND ${PROJECT_SOURCE_DIR}/tests/tools/eval_cli_test.sh $<TARGET_FILE:d4gr-eval>)

# The paper preset replays the research code's 86 HTN traces step by step
# (tests/engine/traces, translated by tools/translate_traces.py).
find_package(Python3 COMPONENTS Interpreter)
if(Python3_Interpreter_FOUND)
  add_test(NAME paper_trace_replay
           COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/tools/replay_traces.py $<TARGET_FILE:d4gr-eval>
                   ${PROJECT_SOURCE_DIR}/tests/engine/traces)
endif()
# The published figures reproduce at HEAD (a few rows of docs/results.csv).
add_test(NAME results_reproduce COMMAND ${PROJECT_SOURCE_DIR}/tests/tools/results_reproduce_test.sh $<TARGET_FILE:d4gr-eval>
         ${PROJECT_SOURCE_DIR}/docs/results.csv)
set_tests_properties(results_reproduce PROPERTIES TIMEOUT 120)
