dynfly_add_test(occupancy_map_test SOURCES occupancy_map_test.cpp DEPS dynfly::map)
