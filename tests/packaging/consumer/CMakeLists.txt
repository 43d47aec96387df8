# The packaging test's downstream project: find_package(lgekf) on an installed lgekf (or on a
# build tree), one program linked with each of its targets.
cmake_minimum_required(VERSION 3.16)
project(lgekf_consumer LANGUAGES C)
find_package(lgekf 0.1 CONFIG REQUIRED)
message(STATUS "lgekf ${lgekf_VERSION} from ${lgekf_DIR}")
add_executable(consumer_shared consumer.c)
target_link_libraries(consumer_shared PRIVATE lgekf::lgekf m)
add_executable(consumer_static consumer.c)
target_link_libraries(consumer_static PRIVATE lgekf::lgekf_static m)
