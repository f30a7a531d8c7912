# The JSON contract (nlohmann-json): domain and scenario documents, REST and
# WebSocket message shapes, problem details.
file(GLOB D4GR_API_SOURCES CONFIGURE_DEPENDS src/*.cpp)
add_library(d4gr_api STATIC ${D4GR_API_SOURCES})
target_include_directories(d4gr_api PUBLIC include)
target_link_libraries(d4gr_api PUBLIC d4gr_engine d4gr_storage nlohmann_json::nlohmann_json PRIVATE d4gr_warnings)
