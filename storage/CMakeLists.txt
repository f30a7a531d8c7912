# The store: SQLite (embedded), append-only dialogue log, sessions, tokens.
file(GLOB D4GR_STORAGE_SOURCES CONFIGURE_DEPENDS src/*.cpp)
add_library(d4gr_storage STATIC ${D4GR_STORAGE_SOURCES})
target_include_directories(d4gr_storage PUBLIC include)
target_link_libraries(d4gr_storage PUBLIC SQLite::SQLite3 Threads::Threads PRIVATE d4gr_warnings)
