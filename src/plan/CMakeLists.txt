dynfly_add_library(plan
  SOURCES astar.cpp clearance.cpp path.cpp corridor.cpp
  PUBLIC_DEPS dynfly::map)
