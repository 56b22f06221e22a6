dynfly_add_library(core
  SOURCES field_of_view.cpp geometry.cpp point_cloud.cpp stats.cpp
  PUBLIC_DEPS Eigen3::Eigen)
