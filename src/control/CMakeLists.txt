dynfly_add_library(control
  SOURCES qp_solver.cpp dense_kernels.cpp qp_json.cpp mpc.cpp flatness.cpp
  PUBLIC_DEPS dynfly::core
  PRIVATE_DEPS nlohmann_json::nlohmann_json)
