dynfly_add_library(system
  SOURCES navigator.cpp
  PUBLIC_DEPS dynfly::detect dynfly::track dynfly::map dynfly::plan dynfly::control)
