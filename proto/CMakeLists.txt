# tetflow_proto: the generated C++ messages and gRPC stubs of proto/tetflow/v1/*.proto (and of
# the standard grpc.health.v1 schema, for the clients' health check).
# Include as "tetflow/v1/tetflow.pb.h" / "tetflow/v1/tetflow.grpc.pb.h".
file(GLOB TETFLOW_PROTOS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tetflow/v1/*.proto
     ${CMAKE_CURRENT_SOURCE_DIR}/grpc/health/v1/*.proto)
set(TETFLOW_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${TETFLOW_PROTO_OUT})
get_target_property(TETFLOW_GRPC_PLUGIN gRPC::grpc_cpp_plugin LOCATION)
if(NOT TETFLOW_GRPC_PLUGIN)
  set(TETFLOW_GRPC_PLUGIN /usr/bin/grpc_cpp_plugin)
endif()

set(TETFLOW_PROTO_SRCS)
foreach(proto ${TETFLOW_PROTOS})
  file(RELATIVE_PATH rel ${CMAKE_CURRENT_SOURCE_DIR} ${proto})
  string(REGEX REPLACE "\\.proto$" "" stem ${rel})
  set(outs ${TETFLOW_PROTO_OUT}/${stem}.pb.cc ${TETFLOW_PROTO_OUT}/${stem}.pb.h
           ${TETFLOW_PROTO_OUT}/${stem}.grpc.pb.cc ${TETFLOW_PROTO_OUT}/${stem}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${outs}
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${TETFLOW_PROTO_OUT}
      --grpc_out=${TETFLOW_PROTO_OUT}
      --plugin=protoc-gen-grpc=${TETFLOW_GRPC_PLUGIN}
      ${rel}
    DEPENDS ${proto} protobuf::protoc
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
    COMMENT "protoc ${rel}")
  list(APPEND TETFLOW_PROTO_SRCS ${TETFLOW_PROTO_OUT}/${stem}.pb.cc ${TETFLOW_PROTO_OUT}/${stem}.grpc.pb.cc)
endforeach()

add_library(tetflow_proto STATIC ${TETFLOW_PROTO_SRCS})
# Generated code is not ours to warn about.
target_compile_options(tetflow_proto PRIVATE -Wno-unused-parameter)
target_include_directories(tetflow_proto PUBLIC ${TETFLOW_PROTO_OUT})
target_link_libraries(tetflow_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
set_target_properties(tetflow_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
# For tools (Python stubs, docs): where the .proto files live.
set(TETFLOW_PROTO_DIR ${CMAKE_CURRENT_SOURCE_DIR} CACHE INTERNAL "tetflow .proto root")
