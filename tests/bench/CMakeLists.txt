# Benchmark binaries: not ctest tests (they print figures on corpus-scale inputs).
add_executable(engine_bench engine_bench.cc)
target_link_libraries(engine_bench PRIVATE tetflow_core)
add_executable(topology_bench topology_bench.cc)
target_link_libraries(topology_bench PRIVATE tetflow_core)
