dynfly_add_library(bench
  SOURCES track_eval.cpp
  PUBLIC_DEPS dynfly::track
  PRIVATE_DEPS dynfly::io)
