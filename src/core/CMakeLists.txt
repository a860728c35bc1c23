# segue's C++ libraries as plain CMake targets, without catkin or ROS (the grid_map_core /
# wavemap layout: catkin wraps them from the package's CMakeLists.txt).
#
#   segue_core  the robot library: grids, view masks, the pose scorer, occupancy mapping, feature
#               fusion, perception kernels (Eigen, OpenMP, OctoMap). All a robot needs.
#   segue_sim   the simulator's library on top: the z-buffer rasteriser, the simulator's A*, and
#               (when Embree 3 is found) the Embree ray caster, with SEGUE_WITH_EMBREE defined.
#
# Standalone (a check in scripts/run_tests.sh):  cmake -S src/core -B build && cmake --build build
cmake_minimum_required(VERSION 3.16)
if(CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  project(segue_core LANGUAGES CXX)
  set(CMAKE_CXX_STANDARD 17)
  set(CMAKE_CXX_STANDARD_REQUIRED ON)
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
  if(NOT CMAKE_BUILD_TYPE)
    set(CMAKE_BUILD_TYPE Release)
  endif()
  set(SEGUE_WARNINGS -Wall -Wextra -Werror)
  find_package(Eigen3 REQUIRED NO_MODULE)
  find_package(OpenMP REQUIRED COMPONENTS CXX)
  find_package(octomap REQUIRED)
  find_package(embree 3 QUIET)
endif()

set(SEGUE_INCLUDE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/../../include)
set(SEGUE_SIM_SOURCES
  ${CMAKE_CURRENT_SOURCE_DIR}/raster.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/sim_planner.cpp)
set(SEGUE_EMBREE_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/raster_embree.cpp)
file(GLOB SEGUE_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM SEGUE_CORE_SOURCES ${SEGUE_SIM_SOURCES} ${SEGUE_EMBREE_SOURCES})

add_library(segue_core SHARED ${SEGUE_CORE_SOURCES})
target_include_directories(segue_core PUBLIC $<BUILD_INTERFACE:${SEGUE_INCLUDE_DIR}> $<INSTALL_INTERFACE:include>)
target_include_directories(segue_core SYSTEM PUBLIC ${OCTOMAP_INCLUDE_DIRS})
target_link_libraries(segue_core PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX ${OCTOMAP_LIBRARIES})
target_compile_options(segue_core PRIVATE ${SEGUE_WARNINGS})

add_library(segue_sim SHARED ${SEGUE_SIM_SOURCES})
target_link_libraries(segue_sim PUBLIC segue_core)
target_compile_options(segue_sim PRIVATE ${SEGUE_WARNINGS})
if(embree_FOUND)
  target_sources(segue_sim PRIVATE ${SEGUE_EMBREE_SOURCES})
  target_link_libraries(segue_sim PUBLIC embree)
  target_compile_definitions(segue_sim PUBLIC SEGUE_WITH_EMBREE=1)
  set(SEGUE_WITH_EMBREE ON)
else()
  message(STATUS "segue: Embree 3 not found: segue_sim is built without the Embree ray caster")
  set(SEGUE_WITH_EMBREE OFF)
endif()
if(NOT CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  set(SEGUE_WITH_EMBREE ${SEGUE_WITH_EMBREE} PARENT_SCOPE)
endif()
if(SEGUE_NATIVE)
  target_compile_options(segue_core PRIVATE -march=native)
  target_compile_options(segue_sim PRIVATE -march=native)
endif()
