dynfly_add_test(detect_eval_test SOURCES detect_eval_test.cpp DEPS dynfly::bench dynfly::sim dynfly::io)
dynfly_add_test(closed_loop_test SOURCES closed_loop_test.cpp DEPS dynfly::bench dynfly::sim)
