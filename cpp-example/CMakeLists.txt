# lgekf beside Eigen and KDL: a standalone CMake project (also built in-tree by the top-level
# CMakeLists.txt, which then provides lgekf::lgekf itself).
#
#   cmake -S cpp-example -B build-example -DCMAKE_PREFIX_PATH=<lgekf install prefix or build dir>
#   cmake --build build-example && ctest --test-dir build-example
#
# Needs (Debian/Ubuntu): libeigen3-dev liborocos-kdl-dev libkdl-parser-dev liburdfdom-dev.
# Debian's urdf.pc is broken (it requires pluginlib) and kdl_parser's catkin config drags in ROS,
# so kdl_parser, orocos-kdl and urdfdom_model are linked by name / through their CMake targets.
cmake_minimum_required(VERSION 3.16)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES AND CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
project(lgekf_cpp_example LANGUAGES CXX)

get_filename_component(_example_checkout "${CMAKE_CURRENT_SOURCE_DIR}/.." ABSOLUTE)
set(LGEKF_HUMAN_URDF "${_example_checkout}/../shared/data/human_urdf_robotology/humanSubject01_48dof.urdf"
  CACHE FILEPATH "The 48-dof robotology human URDF (tests that need it are skipped when it is missing)")
option(LGEKF_EXAMPLE_STATIC "Link the example programs with lgekf::lgekf_static instead of lgekf::lgekf" OFF)

set(_in_tree FALSE)
if(TARGET lgekf::lgekf)
  set(_in_tree TRUE)  # built from the top-level project
else()
  find_package(lgekf 0.1 CONFIG REQUIRED)
endif()

# A missing dependency is fatal on its own and with LGEKF_REQUIRE_ALL; in-tree otherwise the
# example is skipped with a warning.
function(example_missing what)
  if(NOT _in_tree OR LGEKF_REQUIRE_ALL)
    message(FATAL_ERROR "cpp-example: ${what} not found (Debian/Ubuntu: apt-get install libeigen3-dev liborocos-kdl-dev libkdl-parser-dev liburdfdom-dev)")
  else()
    message(WARNING "cpp-example: ${what} not found; the C++/KDL tests are skipped")
  endif()
endfunction()

find_package(Eigen3 3.3 CONFIG QUIET)
find_package(orocos_kdl CONFIG QUIET)
find_package(urdfdom CONFIG QUIET)
find_library(OROCOS_KDL_LIBRARY NAMES orocos-kdl HINTS ${orocos_kdl_LIBRARY_DIRS})
find_library(KDL_PARSER_LIBRARY NAMES kdl_parser)
find_path(KDL_PARSER_INCLUDE_DIR kdl_parser/kdl_parser.hpp)
find_path(KDL_INCLUDE_DIR kdl/tree.hpp HINTS ${orocos_kdl_INCLUDE_DIRS})
foreach(_dep Eigen3_FOUND OROCOS_KDL_LIBRARY KDL_INCLUDE_DIR urdfdom_FOUND KDL_PARSER_LIBRARY KDL_PARSER_INCLUDE_DIR)
  if(NOT ${_dep})
    example_missing("${_dep}")
    return()
  endif()
endforeach()
if(TARGET urdfdom::urdfdom_model)
  set(_urdfdom_model urdfdom::urdfdom_model)
else()
  find_library(_urdfdom_model NAMES urdfdom_model REQUIRED)
endif()

add_library(example_kdl INTERFACE)
target_include_directories(example_kdl SYSTEM INTERFACE ${KDL_PARSER_INCLUDE_DIR} ${KDL_INCLUDE_DIR})
target_link_libraries(example_kdl INTERFACE "${KDL_PARSER_LIBRARY}" "${OROCOS_KDL_LIBRARY}"
  ${_urdfdom_model} Eigen3::Eigen)

if(LGEKF_EXAMPLE_STATIC)
  set(_lgekf_target lgekf::lgekf_static)
else()
  set(_lgekf_target lgekf::lgekf)
endif()

foreach(_program fk_compare euler_ekf_kdl)
  add_executable(${_program} src/${_program}.cpp)
  target_link_libraries(${_program} PRIVATE ${_lgekf_target} example_kdl)
  target_compile_features(${_program} PRIVATE cxx_std_17)
  set_target_properties(${_program} PROPERTIES CXX_EXTENSIONS OFF)
  # Without a build type (the top-level build) optimise anyway: the programs time the filters.
  target_compile_options(${_program} PRIVATE -Wall -Wextra -Wpedantic $<$<CONFIG:>:-O2>)
  target_compile_definitions(${_program} PRIVATE $<$<CONFIG:>:EIGEN_NO_DEBUG>)
  if(_in_tree)
    target_compile_options(${_program} PRIVATE -Werror)
    add_dependencies(${_program} lgekf_cargo)
  endif()
endforeach()

# --- tests (ctest) -------------------------------------------------------------------------------
enable_testing()
set(_models "${CMAKE_CURRENT_SOURCE_DIR}/models")
add_test(NAME cpp_example.fk_compare.fk_arm
  COMMAND fk_compare "${_models}/fk_arm.urdf" "${_models}/fk_arm_markers.json")
add_test(NAME cpp_example.euler_ekf_kdl.gimbal
  COMMAND euler_ekf_kdl gimbal "${_models}/gimbal.urdf" "${_models}/gimbal_markers.json")
if(EXISTS "${LGEKF_HUMAN_URDF}")
  add_test(NAME cpp_example.fk_compare.human48
    COMMAND fk_compare "${LGEKF_HUMAN_URDF}" "${_models}/human48_markers.json")
  add_test(NAME cpp_example.euler_ekf_kdl.fullbody
    COMMAND euler_ekf_kdl fullbody "${LGEKF_HUMAN_URDF}" "${_models}/human48_markers.json")
elseif(_in_tree AND LGEKF_REQUIRE_ALL)
  message(FATAL_ERROR "cpp-example: ${LGEKF_HUMAN_URDF} is missing (LGEKF_HUMAN_URDF)")
else()
  message(WARNING "cpp-example: ${LGEKF_HUMAN_URDF} is missing; the 48-dof human tests are skipped")
endif()
