cmake_minimum_required(VERSION 3.22)
project(dynfly VERSION 0.1.0 LANGUAGES CXX)

# Release by default: benchmarks and the main job are only meaningful optimized.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DYNFLY_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(DYNFLY_BUILD_TESTS "Build the GoogleTest suites" ON)
option(DYNFLY_BUILD_BENCHMARKS "Build the Google Benchmark targets" ON)
# The browser viewer (viewer/, docs/viewer.md) is built with Node.js from the npm packages that
# scripts/setup.sh installs, and embedded in the dynfly program. AUTO: when they are there.
set(DYNFLY_VIEWER AUTO CACHE STRING "Embed the browser viewer in dynfly: AUTO, ON or OFF")
set_property(CACHE DYNFLY_VIEWER PROPERTY STRINGS AUTO ON OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(DynflyTarget)
include(GNUInstallDirs)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(embree 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

add_subdirectory(src/core)
add_subdirectory(src/io)
add_subdirectory(src/detect)
add_subdirectory(src/track)
add_subdirectory(src/map)
add_subdirectory(src/control)
add_subdirectory(src/plan)
add_subdirectory(src/system)
add_subdirectory(src/sim)
add_subdirectory(src/bench)
add_subdirectory(apps)

if(DYNFLY_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()

if(DYNFLY_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()

# Install rules and the exported CMake package: find_package(dynfly) gives dynfly::core, dynfly::sim.
include(CMakePackageConfigHelpers)
install(EXPORT dynflyTargets NAMESPACE dynfly:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dynfly)
configure_package_config_file(cmake/dynflyConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/dynflyConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dynfly)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/dynflyConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/dynflyConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/dynflyConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/dynfly)
install(DIRECTORY scenes/ DESTINATION ${CMAKE_INSTALL_DATADIR}/dynfly/scenes)
