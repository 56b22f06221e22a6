dynfly_add_test(detector_test SOURCES detector_test.cpp DEPS dynfly::detect)
