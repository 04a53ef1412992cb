# The gRPC job server: a library (tests and the C++ client tests start it in-process) and the
# tetflow-server executable. The server knows the engine only through core/pipeline, core/io
# and core/quality.
if(NOT TARGET tetflow_proto)
  return()
endif()

# The HTTP side: Debian's cpp-httplib (compiled library, pkg-config) and prometheus-cpp's core
# (metrics registry and text format); the page's files are embedded at build time.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
find_package(prometheus-cpp CONFIG REQUIRED)
# The shared job store: PostgreSQL's C client library (Debian libpq-dev).
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)
set(TETFLOW_HTTP_PAGE ${CMAKE_CURRENT_SOURCE_DIR}/http_page/index.html ${CMAKE_CURRENT_SOURCE_DIR}/http_page/page.js
    ${CMAKE_CURRENT_SOURCE_DIR}/http_page/page.css)
string(REPLACE ";" "|" TETFLOW_HTTP_PAGE_ARG "${TETFLOW_HTTP_PAGE}")
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/http_assets.cc
  COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/http_assets.cc -DIN=${TETFLOW_HTTP_PAGE_ARG}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/http_embed.cmake
  DEPENDS ${TETFLOW_HTTP_PAGE} ${CMAKE_CURRENT_SOURCE_DIR}/http_embed.cmake
  COMMENT "embedding the dashboard page"
  VERBATIM)

add_library(tetflow_server_lib STATIC
  auth.cc
  http_server.cc
  ${CMAKE_CURRENT_BINARY_DIR}/http_assets.cc
  metrics.cc
  job_access.cc
  field_limits.cc
  idle_watchdog.cc
  job_manager.cc
  mesh_convert.cc
  server.cc
  postgres_job_store.cc
  sqlite_job_store.cc
  tetflow_service.cc
  engine_runner.cc)
target_include_directories(tetflow_server_lib PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tetflow_server_lib PUBLIC
  tetflow_core tetflow_proto gRPC::grpc++ gRPC::grpc++_reflection SQLite::SQLite3 prometheus-cpp::core
  absl::status absl::statusor absl::strings absl::time)
# httplib's configuration macros (TLS, compression) are for http_server.cc alone.
target_link_libraries(tetflow_server_lib PRIVATE PkgConfig::HTTPLIB PkgConfig::LIBPQ)

add_executable(tetflow-server main.cc)
target_link_libraries(tetflow-server PRIVATE tetflow_server_lib absl::flags absl::flags_parse absl::flags_usage)
install(TARGETS tetflow-server RUNTIME DESTINATION bin)


# Load benchmark (a command that prints figures, not a test).
add_executable(tetflow-loadtest loadtest.cc)
target_link_libraries(tetflow-loadtest PRIVATE tetflow_server_lib absl::flags absl::flags_parse)
