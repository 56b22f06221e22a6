add_executable(dynfly main.cpp record_command.cpp eval_command.cpp run_command.cpp qp_command.cpp)
target_link_libraries(dynfly PRIVATE dynfly::sim dynfly::bench dynfly::control CLI11::CLI11 nlohmann_json::nlohmann_json)
dynfly_target_options(dynfly)
install(TARGETS dynfly EXPORT dynflyTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# `dynfly bench` runs scripts/plot_bench.py from the source tree for its plots.
target_compile_definitions(dynfly PRIVATE DYNFLY_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
