add_subdirectory(core)
add_subdirectory(sim)
add_subdirectory(io)
add_subdirectory(track)
add_subdirectory(map)
# find_package(dynfly) from an installed tree (skipped under sanitizers: the consumer is not instrumented).
if(NOT DYNFLY_SANITIZE)
  add_test(NAME install_consumer COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.sh ${PROJECT_BINARY_DIR})
endif()
