# Front-end tests (ctest label `frontend`): the command lines' rough edges, the HTTP side, its
# /metrics and event streams, and the dashboard page in a headless browser. Each is a pytest
# file run by Debian's /usr/bin/python3 against this build's binaries; a test whose Debian
# package is missing (chromium, python3-prometheus-client, ...) skips and says which.
if(NOT TARGET tetflow-server OR NOT TARGET tetflow)
  return()
endif()
file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.py)
foreach(t ${tests})
  get_filename_component(name ${t} NAME_WE)
  add_test(NAME frontend_${name}
           COMMAND /usr/bin/python3 -m pytest -q -rs -p no:cacheprovider ${t}
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(frontend_${name} PROPERTIES LABELS frontend TIMEOUT 300
    ENVIRONMENT "TETFLOW_BUILD_DIR=${CMAKE_BINARY_DIR};TETFLOW_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endforeach()
