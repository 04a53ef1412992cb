# The gRPC job server: a library (tests and the C++ client tests start it in-process) and the
# tetflow-server executable. The server knows the engine only through core/pipeline, core/io
# and core/quality.
if(NOT TARGET tetflow_proto)
  return()
endif()

add_library(tetflow_server_lib STATIC
  auth.cc
  job_access.cc
  job_manager.cc
  mesh_convert.cc
  server.cc
  sqlite_job_store.cc
  tetflow_service.cc
  engine_runner.cc)
target_include_directories(tetflow_server_lib PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tetflow_server_lib PUBLIC
  tetflow_core tetflow_proto gRPC::grpc++ gRPC::grpc++_reflection SQLite::SQLite3
  absl::status absl::statusor absl::strings absl::time)

add_executable(tetflow-server main.cc)
target_link_libraries(tetflow-server PRIVATE tetflow_server_lib absl::flags absl::flags_parse absl::flags_usage)
install(TARGETS tetflow-server RUNTIME DESTINATION bin)


# Load benchmark (a command that prints figures, not a test).
add_executable(tetflow-loadtest loadtest.cc)
target_link_libraries(tetflow-loadtest PRIVATE tetflow_server_lib absl::flags absl::flags_parse)
