dynfly_add_library(bench
  SOURCES track_eval.cpp detect_eval.cpp trial.cpp campaign.cpp replay.cpp
  PUBLIC_DEPS dynfly::track dynfly::detect dynfly::system dynfly::sim
  PRIVATE_DEPS dynfly::io nlohmann_json::nlohmann_json)
find_package(Threads REQUIRED)
target_link_libraries(dynfly_bench PRIVATE Threads::Threads)
# The machine block of results.json names the build type and the commit it was built from. The
# commit is read at every build (not when CMake configures, which a rebuild after a commit
# does not repeat) into a generated source, rewritten only when it changes.
set(build_commit_cpp ${CMAKE_CURRENT_BINARY_DIR}/build_commit.cpp)
add_custom_target(dynfly_build_commit
  COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DOUT=${build_commit_cpp} -P ${PROJECT_SOURCE_DIR}/cmake/BuildCommit.cmake
  BYPRODUCTS ${build_commit_cpp} VERBATIM)
target_sources(dynfly_bench PRIVATE ${build_commit_cpp})
add_dependencies(dynfly_bench dynfly_build_commit)
set_source_files_properties(campaign.cpp PROPERTIES COMPILE_DEFINITIONS "DYNFLY_BUILD_TYPE=\"${CMAKE_BUILD_TYPE}\"")
