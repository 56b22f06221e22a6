add_subdirectory(core)
add_subdirectory(sim)
add_subdirectory(io)
add_subdirectory(detect)
add_subdirectory(track)
add_subdirectory(map)
add_subdirectory(control)
add_subdirectory(plan)
add_subdirectory(bench)
# find_package(dynfly) from an installed tree (skipped under sanitizers: the consumer is not instrumented).
if(NOT DYNFLY_SANITIZE)
  add_test(NAME install_consumer COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.sh ${PROJECT_BINARY_DIR})
endif()
# The viewer end to end in Debian's headless chromium (viewer/test/e2e.mjs): a recorded run,
# `dynfly view` both ways, the drawing, the controls and the errors.
if(DYNFLY_VIEWER_BUILT)
  add_test(NAME viewer_e2e COMMAND ${DYNFLY_NODE} ${PROJECT_SOURCE_DIR}/viewer/test/e2e.mjs --dynfly $<TARGET_FILE:dynfly>
                                   --out ${PROJECT_BINARY_DIR}/viewer-e2e)
  set_tests_properties(viewer_e2e PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
endif()
