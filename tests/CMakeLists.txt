# Tests mirror the source tree: one GoogleTest executable per room.
include(GoogleTest)
set(D4GR_SOURCE_DIR ${PROJECT_SOURCE_DIR})
add_subdirectory(engine)
add_subdirectory(api)
add_subdirectory(storage)
add_subdirectory(server)
