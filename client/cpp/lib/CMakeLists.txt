# tetflow_client: the C++ client library over the generated tetflow.v1 stub (see tetflow_client.h).
add_library(tetflow_client STATIC tetflow_client.cc client_files.cc)
target_link_libraries(tetflow_client PUBLIC tetflow_proto tetflow_core gRPC::grpc++)
target_include_directories(tetflow_client PUBLIC ${PROJECT_SOURCE_DIR})
