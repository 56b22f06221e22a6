dynfly_add_library(detect
  SOURCES detector.cpp frame_out.cpp
  PUBLIC_DEPS dynfly::core)
