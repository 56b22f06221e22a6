# The viewer page: esbuild bundles viewer/ into one HTML file, which is embedded as a byte array.
set(viewer_html "")
if(NOT DYNFLY_VIEWER STREQUAL "OFF")
  find_program(DYNFLY_NODE node)
  set(viewer_dir ${PROJECT_SOURCE_DIR}/viewer)
  if(DYNFLY_NODE AND EXISTS ${viewer_dir}/node_modules/esbuild AND EXISTS ${viewer_dir}/node_modules/three)
    set(viewer_html ${CMAKE_CURRENT_BINARY_DIR}/viewer.html)
    file(GLOB viewer_sources CONFIGURE_DEPENDS ${viewer_dir}/src/*)
    add_custom_command(
      OUTPUT ${viewer_html}
      COMMAND ${DYNFLY_NODE} ${viewer_dir}/build.mjs --out ${viewer_html}
      DEPENDS ${viewer_sources} ${viewer_dir}/build.mjs ${viewer_dir}/inline.mjs ${viewer_dir}/package-lock.json
      COMMENT "Building the viewer page (viewer/build.mjs)"
      VERBATIM)
  elseif(DYNFLY_VIEWER STREQUAL "ON")
    message(FATAL_ERROR "DYNFLY_VIEWER=ON needs node and viewer/node_modules: run scripts/setup.sh (or configure with -DDYNFLY_VIEWER=OFF)")
  else()
    message(STATUS "dynfly: the viewer is not built (no node or viewer/node_modules: scripts/setup.sh installs them)")
  endif()
endif()
set(DYNFLY_VIEWER_BUILT ${viewer_html} PARENT_SCOPE)
set(DYNFLY_NODE ${DYNFLY_NODE} PARENT_SCOPE)
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/viewer_html.cpp
  COMMAND ${CMAKE_COMMAND} -DINPUT=${viewer_html} -DOUTPUT=${CMAKE_CURRENT_BINARY_DIR}/viewer_html.cpp -DSYMBOL=kViewerHtml
          -DNAMESPACE=dynfly::apps -P ${PROJECT_SOURCE_DIR}/cmake/EmbedFile.cmake
  DEPENDS ${viewer_html} ${PROJECT_SOURCE_DIR}/cmake/EmbedFile.cmake
  VERBATIM)

add_executable(dynfly main.cpp record_command.cpp eval_command.cpp run_command.cpp qp_command.cpp view_command.cpp
                      ${CMAKE_CURRENT_BINARY_DIR}/viewer_html.cpp)
target_link_libraries(dynfly PRIVATE dynfly::sim dynfly::bench dynfly::control CLI11::CLI11 nlohmann_json::nlohmann_json)
dynfly_target_options(dynfly)
install(TARGETS dynfly EXPORT dynflyTargets RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# `dynfly bench` runs scripts/plot_bench.py from the source tree for its plots.
target_compile_definitions(dynfly PRIVATE DYNFLY_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
