# Client tests (LABELS client): the C++ library against an in-process fake server, and the
# `tetflow` remote verbs against the real tetflow-server binary (skipped where it is not built).
if(NOT TARGET tetflow_client)
  return()
endif()
add_library(tetflow_fake_server STATIC fake_server.cc)
target_link_libraries(tetflow_fake_server PUBLIC tetflow_proto gRPC::grpc++)
target_include_directories(tetflow_fake_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})

add_executable(client_lib_test client_lib_test.cc)
target_link_libraries(client_lib_test PRIVATE tetflow_client tetflow_fake_server tetflow_test_support tetflow_gtest_main)
add_test(NAME client_lib_test COMMAND client_lib_test)
set_tests_properties(client_lib_test PROPERTIES LABELS client TIMEOUT 300 SKIP_RETURN_CODE 77)

# Against the real server binary (and the CLI): only where both are built.
if(TARGET tetflow-server)
  add_executable(client_server_test client_server_test.cc)
  target_link_libraries(client_server_test PRIVATE tetflow_client tetflow_test_support tetflow_gtest_main)
  target_compile_definitions(client_server_test PRIVATE
    TETFLOW_SERVER_BINARY="$<TARGET_FILE:tetflow-server>")
  add_dependencies(client_server_test tetflow-server)
  if(TARGET tetflow)
    target_compile_definitions(client_server_test PRIVATE TETFLOW_CLI_BINARY="$<TARGET_FILE:tetflow>")
    add_dependencies(client_server_test tetflow)
  endif()
  add_test(NAME client_server_test COMMAND client_server_test)
  set_tests_properties(client_server_test PROPERTIES LABELS client TIMEOUT 600 SKIP_RETURN_CODE 77)
endif()

# The in-process server at its edges through the library and the raw stub (TLS, result files,
# .gz / TetGen submits, malformed streams, size limits).
if(TARGET tetflow_server_test_util)
  add_executable(server_edges_test server_edges_test.cc)
  target_link_libraries(server_edges_test PRIVATE tetflow_client tetflow_server_test_util tetflow_gtest_main)
  target_include_directories(server_edges_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../server)
  add_test(NAME server_edges_test COMMAND server_edges_test)
  set_tests_properties(server_edges_test PROPERTIES LABELS client TIMEOUT 300 SKIP_RETURN_CODE 77)
endif()

# server/mesh_convert alone and against the client library's converters.
if(TARGET tetflow_server_lib)
  add_executable(mesh_convert_test mesh_convert_test.cc)
  target_link_libraries(mesh_convert_test PRIVATE tetflow_client tetflow_server_lib tetflow_test_support tetflow_gtest_main)
  add_test(NAME mesh_convert_test COMMAND mesh_convert_test)
  set_tests_properties(mesh_convert_test PROPERTIES LABELS client TIMEOUT 300 SKIP_RETURN_CODE 77)
endif()
