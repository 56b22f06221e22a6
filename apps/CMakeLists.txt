add_executable(dynfly main.cpp record_command.cpp eval_command.cpp qp_command.cpp)
target_link_libraries(dynfly PRIVATE dynfly::sim dynfly::bench dynfly::control CLI11::CLI11 nlohmann_json::nlohmann_json)
dynfly_target_options(dynfly)
install(TARGETS dynfly EXPORT dynflyTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
