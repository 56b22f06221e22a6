dynfly_add_library(bench
  SOURCES track_eval.cpp detect_eval.cpp
  PUBLIC_DEPS dynfly::track dynfly::detect
  PRIVATE_DEPS dynfly::io nlohmann_json::nlohmann_json)
