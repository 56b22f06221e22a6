dynfly_add_library(detect
  SOURCES detector.cpp frame_out.cpp
  PUBLIC_DEPS dynfly::core)
# The projection loops (detector.cpp, ProjectBatch) vectorize only when sqrt sets no errno and
# floating-point compares may be evaluated unconditionally. Neither changes a value; nothing
# here reads errno or floating-point exception flags.
set_source_files_properties(detector.cpp PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")
