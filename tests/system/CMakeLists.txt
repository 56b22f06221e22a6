dynfly_add_test(navigator_test SOURCES navigator_test.cpp DEPS dynfly::system)
