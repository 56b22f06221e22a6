dynfly_add_library(map
  SOURCES occupancy_map.cpp ray_walk_avx512.cpp
  PUBLIC_DEPS dynfly::core)
# The packet ray walker alone is built for AVX-512 (F and CD); the map calls it only on CPUs
# that have it (detail::HaveAvx512RayWalk), so the library still runs on any x86-64.
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag("-mavx512f -mavx512cd -mpopcnt" DYNFLY_HAVE_AVX512_FLAGS)
if(DYNFLY_HAVE_AVX512_FLAGS AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64")
  set_source_files_properties(ray_walk_avx512.cpp PROPERTIES COMPILE_OPTIONS "-mavx512f;-mavx512cd;-mpopcnt")
endif()
