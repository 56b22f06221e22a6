dynfly_add_library(detect
  SOURCES detector.cpp frame_out.cpp
  PUBLIC_DEPS dynfly::core)
# The projection loops (detector.cpp, ProjectPoints) vectorize only when sqrt sets no errno and
# floating-point compares may be evaluated unconditionally. Neither changes a value; nothing
# here reads errno or floating-point exception flags. No contraction into fused multiply-adds:
# ProjectPoints' AVX-512 clone would otherwise round differently from the baseline build, and
# the labels would depend on the CPU.
set_source_files_properties(detector.cpp PROPERTIES COMPILE_OPTIONS
  "-fno-math-errno;-fno-trapping-math;-ffp-contract=off")
