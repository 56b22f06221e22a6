add_executable(sim_benchmarks sim_benchmarks.cpp)
target_link_libraries(sim_benchmarks PRIVATE dynfly::sim benchmark::benchmark)
dynfly_target_options(sim_benchmarks)
if(DYNFLY_BUILD_TESTS)
  # Smoke run so that the benchmarks cannot rot; speed is measured by running the binary by hand.
  add_test(NAME benchmarks_smoke COMMAND sim_benchmarks --benchmark_min_time=0.01 --benchmark_filter=.)
endif()
