add_executable(dynfly main.cpp record_command.cpp)
target_link_libraries(dynfly PRIVATE dynfly::sim CLI11::CLI11)
dynfly_target_options(dynfly)
install(TARGETS dynfly EXPORT dynflyTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
