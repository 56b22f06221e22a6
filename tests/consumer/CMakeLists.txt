# A tiny project that uses an installed dynfly through find_package(dynfly).
cmake_minimum_required(VERSION 3.22)
project(dynfly_consumer LANGUAGES CXX)
find_package(dynfly REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE dynfly::sim)
