dynfly_add_library(core
  SOURCES geometry.cpp point_cloud.cpp
  PUBLIC_DEPS Eigen3::Eigen)
