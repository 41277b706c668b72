# haze::scene — mesh import (tinygltf, CGAL soup I/O), CGAL repair, Embree ray
# tracing. Depends only on its third-party libraries and haze::format's
# header-only math and error types.
file(GLOB HAZE_SCENE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/scene/*.cpp)
add_library(haze_scene STATIC ${HAZE_SCENE_SOURCES})
add_library(haze::scene ALIAS haze_scene)
target_include_directories(haze_scene PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(haze_scene
  PUBLIC haze_format
  PRIVATE embree TinyGLTF::TinyGLTF CGAL::CGAL nlohmann_json::nlohmann_json TBB::tbb Threads::Threads)
haze_target_defaults(haze_scene)

# haze::bake — the bake itself, and the thin haze-bake tool over it.
file(GLOB HAZE_BAKE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/bake/*.cpp)
if(HAZE_BAKE_SOURCES)
  add_library(haze_bake STATIC ${HAZE_BAKE_SOURCES})
  add_library(haze::bake ALIAS haze_bake)
  target_include_directories(haze_bake PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(haze_bake PUBLIC haze_format haze_scene
    PRIVATE nlohmann_json::nlohmann_json TBB::tbb Threads::Threads)
  haze_target_defaults(haze_bake)
  # The projection's float loop that builds cone directions vectorises only
  # when sqrt need not set errno and a compare-and-select need not keep FP
  # traps; nothing in that file reads errno or the FP exception flags, and
  # neither option changes a rounded result.
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/bake/projection.cpp
      PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")
  endif()
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/tools/haze_bake_main.cpp)
    add_executable(haze-bake ${CMAKE_CURRENT_SOURCE_DIR}/tools/haze_bake_main.cpp)
    target_link_libraries(haze-bake PRIVATE haze_bake CLI11::CLI11)
    target_include_directories(haze-bake PRIVATE ${CMAKE_SOURCE_DIR}/cli)
    haze_target_defaults(haze-bake)
  endif()
endif()
