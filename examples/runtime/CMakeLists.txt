# A program that links haze::format alone (examples/runtime/haze_runtime_example.cpp).
# Built in the haze tree (the tests run it) or on its own against an installed haze:
#   cmake -S examples/runtime -B build/runtime -DCMAKE_PREFIX_PATH=<haze prefix>
cmake_minimum_required(VERSION 3.25)
if(NOT TARGET haze::format)
  project(haze_runtime_example LANGUAGES CXX)
  set(CMAKE_CXX_STANDARD 20)
  set(CMAKE_CXX_STANDARD_REQUIRED ON)
  find_package(haze CONFIG REQUIRED)
endif()
add_executable(haze-runtime-example haze_runtime_example.cpp)
target_link_libraries(haze-runtime-example PRIVATE haze::format)
