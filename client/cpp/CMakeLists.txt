# The `tetflow` command line. Local verbs (stats, convert, improve) call core directly; remote
# verbs (submit, watch, ...) use the client library over the generated stub. Each verb is one
# file cli/cmd_*.cc that registers itself, so the verb list is the folder list.
if(TETFLOW_CORE_ONLY)
  return()
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/lib/CMakeLists.txt AND TARGET tetflow_proto)
  add_subdirectory(lib)
endif()
file(GLOB TETFLOW_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cc)
if(NOT TARGET tetflow_client)
  list(FILTER TETFLOW_CLI_SOURCES EXCLUDE REGEX "cmd_remote.*\\.cc$")
endif()
if(NOT EXISTS ${PROJECT_SOURCE_DIR}/core/io/mesh_io.cc)  # until the readers land
  return()
endif()
add_executable(tetflow ${TETFLOW_CLI_SOURCES})
target_link_libraries(tetflow PRIVATE tetflow_core)
if(TARGET tetflow_client)
  target_link_libraries(tetflow PRIVATE tetflow_client)
endif()
install(TARGETS tetflow RUNTIME DESTINATION bin)
