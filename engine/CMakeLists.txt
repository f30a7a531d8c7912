# The engine: a pure C++ library (no I/O, no JSON, no SQL).
file(GLOB D4GR_ENGINE_SOURCES CONFIGURE_DEPENDS src/*.cpp)
add_library(d4gr_engine STATIC ${D4GR_ENGINE_SOURCES})
target_include_directories(d4gr_engine PUBLIC include)
target_link_libraries(d4gr_engine PRIVATE d4gr_warnings)
