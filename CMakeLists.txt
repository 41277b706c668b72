cmake_minimum_required(VERSION 3.25)
project(haze VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(HAZE_BUILD_TESTS "Build the test suite" ON)
option(HAZE_BUILD_BENCH "Build the benchmarks" ON)
set(HAZE_SHARED_DIR "${CMAKE_SOURCE_DIR}/../shared" CACHE PATH
    "The project's shared/ folder (test data written by other tools)")

list(APPEND CMAKE_MODULE_PATH "${CMAKE_SOURCE_DIR}/cmake")
include(HazeDependencies)
include(HazeWarnings)

add_subdirectory(format)
add_subdirectory(baker)
add_subdirectory(viewer)
# A runtime's view: a program that links haze::format alone.
add_subdirectory(examples/runtime)

if(HAZE_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(HAZE_BUILD_BENCH AND EXISTS "${CMAKE_SOURCE_DIR}/bench/CMakeLists.txt")
  add_subdirectory(bench)
endif()
