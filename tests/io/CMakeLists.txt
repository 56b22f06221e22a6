dynfly_add_test(sequence_test SOURCES sequence_test.cpp DEPS dynfly::io)
