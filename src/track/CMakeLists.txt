dynfly_add_library(track
  SOURCES hungarian.cpp dbscan.cpp tracker.cpp
  PUBLIC_DEPS dynfly::core)
