dynfly_add_library(io
  SOURCES sequence.cpp
  PUBLIC_DEPS dynfly::core)
