cmake_minimum_required(VERSION 3.25)
project(tetflow VERSION 0.1.0 LANGUAGES CXX)

# Release by default; the test script adds an ASan+UBSan build of core and its tests.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(TETFLOW_CORE_ONLY "Build only core/ and its tests (no gRPC server or clients)" OFF)
option(TETFLOW_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(TETFLOW_TESTS "Build the tests" ON)

add_compile_options(-Wall -Wextra)
if(TETFLOW_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(absl REQUIRED)
find_package(ZLIB REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenMP REQUIRED)

add_subdirectory(core)
if(NOT TETFLOW_CORE_ONLY)
  find_package(Protobuf REQUIRED)
  find_package(gRPC CONFIG REQUIRED)  # gRPC::grpc++, gRPC::grpc++_reflection, gRPC::grpc_cpp_plugin
  find_package(SQLite3 REQUIRED)
  # proto/ and server/ are added as they land; the service issue owns them.
  if(EXISTS ${PROJECT_SOURCE_DIR}/proto/CMakeLists.txt)
    add_subdirectory(proto)
  endif()
  if(EXISTS ${PROJECT_SOURCE_DIR}/server/CMakeLists.txt)
    add_subdirectory(server)
  endif()
endif()
add_subdirectory(client/cpp)

if(TETFLOW_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
