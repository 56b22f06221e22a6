dynfly_add_library(bench
  SOURCES track_eval.cpp detect_eval.cpp trial.cpp campaign.cpp replay.cpp
  PUBLIC_DEPS dynfly::track dynfly::detect dynfly::system dynfly::sim
  PRIVATE_DEPS dynfly::io nlohmann_json::nlohmann_json)
find_package(Threads REQUIRED)
target_link_libraries(dynfly_bench PRIVATE Threads::Threads)
# The machine block of results.json names the build type and the commit it was built from.
execute_process(COMMAND git rev-parse --short HEAD WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                OUTPUT_VARIABLE DYNFLY_COMMIT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(NOT DYNFLY_COMMIT)
  set(DYNFLY_COMMIT unknown)
endif()
set_source_files_properties(campaign.cpp PROPERTIES COMPILE_DEFINITIONS
  "DYNFLY_BUILD_TYPE=\"${CMAKE_BUILD_TYPE}\";DYNFLY_COMMIT=\"${DYNFLY_COMMIT}\"")
