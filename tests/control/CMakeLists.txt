dynfly_add_test(control_test
  SOURCES qp_solver_test.cpp qp_reference_test.cpp qp_json_test.cpp mpc_test.cpp flatness_test.cpp docs_test.cpp
          allocation_counter.cpp
  DEPS dynfly::control dynfly::sim nlohmann_json::nlohmann_json)
# `dynfly qp` on the example of docs/control.md.
add_test(NAME dynfly_qp_example COMMAND dynfly qp ${CMAKE_CURRENT_SOURCE_DIR}/qp_example.json --json -)
set_tests_properties(dynfly_qp_example PROPERTIES PASS_REGULAR_EXPRESSION "\"status\": \"solved\"")
