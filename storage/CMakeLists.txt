# The store: sessions, the append-only dialogue log, tokens, domain documents, on SQLite
# (embedded) or PostgreSQL (libpq), behind one interface (store.hpp).
file(GLOB D4GR_STORAGE_SOURCES CONFIGURE_DEPENDS src/*.cpp)
add_library(d4gr_storage STATIC ${D4GR_STORAGE_SOURCES})
target_include_directories(d4gr_storage PUBLIC include)
target_link_libraries(d4gr_storage PUBLIC SQLite::SQLite3 PkgConfig::LIBPQ Threads::Threads
                      PRIVATE d4gr_warnings)
