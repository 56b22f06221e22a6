dynfly_add_test(detect_eval_test SOURCES detect_eval_test.cpp DEPS dynfly::bench dynfly::sim dynfly::io)
