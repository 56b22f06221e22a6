dynfly_add_test(plan_test SOURCES astar_test.cpp clearance_test.cpp path_test.cpp corridor_test.cpp DEPS dynfly::plan)
