dynfly_add_test(hungarian_test SOURCES hungarian_test.cpp DEPS dynfly::track)
dynfly_add_test(dbscan_test SOURCES dbscan_test.cpp DEPS dynfly::track)
dynfly_add_test(tracker_test SOURCES tracker_test.cpp DEPS dynfly::track)
dynfly_add_test(view_test SOURCES view_test.cpp DEPS dynfly::track)
