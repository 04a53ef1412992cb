# libFuzzer targets for every mesh reader and for the server's submit assembler, built with
# Debian's clang under AddressSanitizer + UndefinedBehaviorSanitizer. A project of its own
# (scripts/fuzz configures it with clang++), compiling only what the readers need: core/io,
# core/mesh, and for the assembler server/mesh_convert.cc with the generated messages.
cmake_minimum_required(VERSION 3.25)
project(tetflow_fuzz LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "fuzz/: libFuzzer needs clang (configure with -DCMAKE_CXX_COMPILER=clang++)")
endif()
get_filename_component(TETFLOW_ROOT ${CMAKE_CURRENT_SOURCE_DIR}/.. ABSOLUTE)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(absl REQUIRED)
find_package(ZLIB REQUIRED)
find_package(OpenMP REQUIRED)
find_package(Protobuf REQUIRED)

set(SAN -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
add_compile_options(${SAN} -fsanitize=fuzzer-no-link -g -O1)
add_link_options(${SAN})

file(GLOB READER_SOURCES ${TETFLOW_ROOT}/core/io/*.cc ${TETFLOW_ROOT}/core/mesh/*.cc)
add_library(fuzz_readers STATIC ${READER_SOURCES})
target_include_directories(fuzz_readers PUBLIC ${TETFLOW_ROOT})
target_link_libraries(fuzz_readers PUBLIC
  Eigen3::Eigen absl::status absl::statusor absl::strings absl::str_format absl::flat_hash_map
  absl::span absl::time ZLIB::ZLIB OpenMP::OpenMP_CXX)

# Only the messages (no gRPC stubs): what the assembler reads.
set(GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${GEN})
add_custom_command(
  OUTPUT ${GEN}/tetflow/v1/tetflow.pb.cc ${GEN}/tetflow/v1/tetflow.pb.h
  COMMAND protobuf::protoc --proto_path=${TETFLOW_ROOT}/proto --cpp_out=${GEN} tetflow/v1/tetflow.proto
  DEPENDS ${TETFLOW_ROOT}/proto/tetflow/v1/tetflow.proto
  COMMENT "protoc tetflow.proto (messages)")
# options.cc: the submit checks job options by name (the engine's option table).
add_library(fuzz_submit_lib STATIC ${GEN}/tetflow/v1/tetflow.pb.cc ${TETFLOW_ROOT}/server/mesh_convert.cc
  ${TETFLOW_ROOT}/core/pipeline/options.cc)
target_include_directories(fuzz_submit_lib PUBLIC ${GEN})
target_compile_options(fuzz_submit_lib PRIVATE -Wno-unused-parameter)
target_link_libraries(fuzz_submit_lib PUBLIC fuzz_readers protobuf::libprotobuf)

foreach(t medit meshb gmsh vtu vtk tetgen gzip submit)
  add_executable(fuzz_${t} ${t}_fuzzer.cc)
  target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  if(t STREQUAL "submit")
    target_link_libraries(fuzz_${t} PRIVATE fuzz_submit_lib)
  else()
    target_link_libraries(fuzz_${t} PRIVATE fuzz_readers)
  endif()
endforeach()
