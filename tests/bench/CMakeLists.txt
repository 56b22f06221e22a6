dynfly_add_test(detect_eval_test SOURCES detect_eval_test.cpp DEPS dynfly::bench dynfly::sim dynfly::io)
dynfly_add_test(closed_loop_test SOURCES closed_loop_test.cpp DEPS dynfly::bench dynfly::sim)
# `dynfly bench` with its PNG plots, end to end (Release only: two instrumented flights would
# spend a minute on what the unit tests above already cover under the sanitizers).
if(NOT DYNFLY_SANITIZE)
  add_test(NAME bench_plots COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/bench_plots.sh $<TARGET_FILE:dynfly>
                                    ${PROJECT_BINARY_DIR}/bench-plots)
endif()
