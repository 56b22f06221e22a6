dynfly_add_library(map
  SOURCES occupancy_map.cpp
  PUBLIC_DEPS dynfly::core)
