# One gtest binary per test file, so a module's tests build and run on their own
# (cmake --build B --target NAME; ctest -R NAME). Data files live in tests/data; the shared
# corpus is optional (tests that use it skip with a message where it is absent).
set(TETFLOW_TEST_DATA ${CMAKE_CURRENT_SOURCE_DIR}/data)
get_filename_component(TETFLOW_SHARED_DIR ${PROJECT_SOURCE_DIR}/../shared ABSOLUTE)

add_library(tetflow_test_support STATIC support/test_support.cc support/independent_check.cc support/server_process.cc)
target_link_libraries(tetflow_test_support PUBLIC tetflow_core GTest::gtest GTest::gmock)
target_compile_definitions(tetflow_test_support PUBLIC
  TETFLOW_TEST_DATA="${TETFLOW_TEST_DATA}" TETFLOW_SHARED_DIR="${TETFLOW_SHARED_DIR}")
target_include_directories(tetflow_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# GoogleTest's main plus skip reporting: exit 77 (ctest: Skipped) when tests were skipped, a failure
# when TETFLOW_ALLOWED_SKIPS forbids the skip (support/gtest_main.cc). Every test sets
# SKIP_RETURN_CODE 77.
add_library(tetflow_gtest_main STATIC support/gtest_main.cc)
target_link_libraries(tetflow_gtest_main PUBLIC GTest::gtest)

function(tetflow_add_tests dir)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*_test.cc)
  foreach(src ${srcs})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE tetflow_test_support tetflow_gtest_main ${ARGN})
    add_test(NAME ${name} COMMAND ${name})
    set_tests_properties(${name} PROPERTIES LABELS ${dir} TIMEOUT 600 SKIP_RETURN_CODE 77)
  endforeach()
endfunction()

tetflow_add_tests(core)
tetflow_add_tests(engine)  # default Improve() on real meshes, judged by support/independent_check
# Every format both ways with meshio (Debian's /usr/bin/python3 and python3-meshio), through the CLI.
if(TARGET tetflow)
  add_test(NAME meshio_cross_test
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/formats/meshio_cross_test.py $<TARGET_FILE:tetflow>)
  set_tests_properties(meshio_cross_test PROPERTIES LABELS formats TIMEOUT 300 SKIP_RETURN_CODE 77)
  # Every local verb of the CLI with its exit codes and messages.
  add_test(NAME cli_verbs_test COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/cli/cli_verbs_test.py $<TARGET_FILE:tetflow>)
  set_tests_properties(cli_verbs_test PROPERTIES LABELS cli TIMEOUT 300)
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()
if(NOT TETFLOW_CORE_ONLY AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/server/CMakeLists.txt)
  add_subdirectory(server)
endif()
if(NOT TETFLOW_CORE_ONLY AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/client/CMakeLists.txt)
  add_subdirectory(client)
endif()
if(NOT TETFLOW_CORE_ONLY AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/frontend/CMakeLists.txt)
  add_subdirectory(frontend)
endif()
