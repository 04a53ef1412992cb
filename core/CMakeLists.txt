# core: the engine. Knows nothing of gRPC or protobuf.
# Each module adds its sources here; one library keeps linking simple.
file(GLOB TETFLOW_CORE_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/mesh/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/quality/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/io/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/interfaces/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/geometry/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/topology/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/refinement/*.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/pipeline/*.cc)
add_library(tetflow_core STATIC ${TETFLOW_CORE_SOURCES})
target_include_directories(tetflow_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(tetflow_core PUBLIC
  Eigen3::Eigen absl::status absl::statusor absl::strings absl::str_format absl::flat_hash_map
  absl::span absl::time absl::synchronization
  nlohmann_json::nlohmann_json ZLIB::ZLIB OpenMP::OpenMP_CXX)
