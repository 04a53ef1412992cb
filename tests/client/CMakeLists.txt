# Client tests (LABELS client): the C++ library against an in-process fake server, and the
# `tetflow` remote verbs against the real tetflow-server binary (skipped where it is not built).
if(NOT TARGET tetflow_client)
  return()
endif()
add_library(tetflow_fake_server STATIC fake_server.cc)
target_link_libraries(tetflow_fake_server PUBLIC tetflow_proto gRPC::grpc++)
target_include_directories(tetflow_fake_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})

add_executable(client_lib_test client_lib_test.cc)
target_link_libraries(client_lib_test PRIVATE tetflow_client tetflow_fake_server GTest::gtest_main)
add_test(NAME client_lib_test COMMAND client_lib_test)
set_tests_properties(client_lib_test PROPERTIES LABELS client TIMEOUT 300)
