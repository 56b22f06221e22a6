add_subdirectory(core)
add_subdirectory(sim)
add_subdirectory(io)
add_subdirectory(detect)
add_subdirectory(track)
add_subdirectory(map)
add_subdirectory(control)
add_subdirectory(plan)
add_subdirectory(system)
add_subdirectory(bench)
# find_package(dynfly) from an installed tree (skipped under sanitizers: the consumer is not instrumented).
if(NOT DYNFLY_SANITIZE)
  add_test(NAME install_consumer COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.sh ${PROJECT_BINARY_DIR})
endif()
# The viewer end to end in Debian's headless chromium (viewer/test/e2e.mjs): a recorded run,
# `dynfly view` both ways, the drawing, the controls and the errors.
# Under the sanitizers the forest flight and the frame-rate measurement are left out (--no-fps),
# and the flight is a short one (seed 25 hits a sphere at 3.02 s): an instrumented 12 s flight takes
# 45 s, and what is under test there is the C++ of `dynfly view`, not the page.
if(DYNFLY_VIEWER_BUILT)
  set(viewer_e2e_args "")
  if(DYNFLY_SANITIZE)
    set(viewer_e2e_args --no-fps --seed 25)
  endif()
  add_test(NAME viewer_e2e COMMAND ${DYNFLY_NODE} ${PROJECT_SOURCE_DIR}/viewer/test/e2e.mjs --dynfly $<TARGET_FILE:dynfly>
                                   --out ${PROJECT_BINARY_DIR}/viewer-e2e ${viewer_e2e_args})
  set_tests_properties(viewer_e2e PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
  # The replay parser, polytope geometry and the pasting contract, in Node.js alone.
  add_test(NAME viewer_unit COMMAND ${DYNFLY_NODE} --test ${PROJECT_SOURCE_DIR}/viewer/test/unit.mjs)
endif()
