# d4gr-server: Boost.Beast HTTP/WebSocket front of the engine (issue 4).
# The network code (Beast) lives in few translation units; a precompiled
# header keeps their builds short. The library half is shared with nothing
# but keeps main.cpp tiny.
add_library(d4gr_server_core STATIC
  src/auth.cpp
  src/config.cpp
  src/domain_registry.cpp
  src/http_session.cpp
  src/listener.cpp
  src/live_session.cpp
  src/logger.cpp
  src/metrics.cpp
  src/request_target.cpp
  src/rest_api.cpp
  src/server.cpp
  src/session_manager.cpp
  src/replica.cpp
  src/shared_state.cpp
  src/websocket_session.cpp)
target_include_directories(d4gr_server_core PUBLIC src)
target_link_libraries(d4gr_server_core
  PUBLIC d4gr_api d4gr_engine d4gr_storage Boost::headers Threads::Threads nlohmann_json::nlohmann_json
  PRIVATE d4gr_warnings)
target_compile_definitions(d4gr_server_core PUBLIC BOOST_ASIO_NO_DEPRECATED BOOST_BEAST_USE_STD_STRING_VIEW)
target_precompile_headers(d4gr_server_core PRIVATE src/pch.hpp)

add_executable(d4gr-server src/main.cpp)
target_link_libraries(d4gr-server PRIVATE d4gr_server_core d4gr_warnings)

# GCC cannot instrument Asio's std::atomic_thread_fence under ThreadSanitizer
# and says so with -Wtsan; that is a note about a third-party header, not a bug here.
if(D4GR_TSAN AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  target_compile_options(d4gr_server_core PUBLIC -Wno-tsan)
endif()
