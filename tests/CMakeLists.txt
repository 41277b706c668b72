include(GoogleTest)

set(HAZE_TEST_DEFINITIONS
  HAZE_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  HAZE_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
  HAZE_SHARED_TESTDATA_DIR="${HAZE_SHARED_DIR}/testdata"
  HAZE_BINARY_DIR="${CMAKE_BINARY_DIR}")

# One test executable per module: tests/<module>/*_test.cpp.
function(haze_module_tests module)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/*_test.cpp)
  if(NOT sources)
    return()
  endif()
  set(target haze_${module}_tests)
  add_executable(${target} ${sources})
  target_link_libraries(${target} PRIVATE ${ARGN} GTest::gtest_main nlohmann_json::nlohmann_json)
  target_compile_definitions(${target} PRIVATE ${HAZE_TEST_DEFINITIONS})
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  haze_target_defaults(${target})
  gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

haze_module_tests(format haze_format)
haze_module_tests(baker haze_scene $<TARGET_NAME_IF_EXISTS:haze_bake>)
haze_module_tests(viewer haze_view)

# The projection tests call the bake's internal projectField.
if(TARGET haze_baker_tests AND TARGET haze_bake)
  target_include_directories(haze_baker_tests PRIVATE ${CMAKE_SOURCE_DIR}/baker/src/bake)
endif()

# The format tests build damaged and "future" assets with OpenVDB directly.
if(TARGET haze_format_tests)
  # The one OpenVDB rewrite helper of the format tests (compiled once).
  target_sources(haze_format_tests PRIVATE format/vdb_rewrite.cpp)
  target_link_libraries(haze_format_tests PRIVATE OpenVDB::openvdb)
  # lobe_lanes_test.cpp calls the internal per-ISA lobe kernels (format/src/kernels/).
  target_include_directories(haze_format_tests PRIVATE ${CMAKE_SOURCE_DIR}/format/src)
endif()

# Tool paths for end-to-end tests.
foreach(t haze_format_tests haze_baker_tests haze_viewer_tests)
  if(TARGET ${t})
    target_compile_definitions(${t} PRIVATE HAZE_VIEW_EXE="$<TARGET_FILE:haze-view>")
    if(TARGET haze-bake)
      target_compile_definitions(${t} PRIVATE HAZE_BAKE_EXE="$<TARGET_FILE:haze-bake>")
      add_dependencies(${t} haze-bake)
    endif()
    add_dependencies(${t} haze-view)
  endif()
endforeach()

# The runtime example links haze::format alone; the viewer tests compare it with FieldSet.
if(TARGET haze_viewer_tests AND TARGET haze-runtime-example)
  target_compile_definitions(haze_viewer_tests PRIVATE HAZE_RUNTIME_EXAMPLE_EXE="$<TARGET_FILE:haze-runtime-example>")
  add_dependencies(haze_viewer_tests haze-runtime-example)
endif()

# libFuzzer targets (clang only; the `fuzz` preset, .ci/fuzz).
option(HAZE_BUILD_FUZZERS "Build the libFuzzer targets in tests/fuzz (needs clang)" OFF)
if(HAZE_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()

# render_reference_test.cpp picks the reference's strategies (viewer/src/render_internal.h).
if(TARGET haze_viewer_tests)
  target_include_directories(haze_viewer_tests PRIVATE ${CMAKE_SOURCE_DIR}/viewer/src)
endif()

# tests/viewer/example_scene_test.cpp bakes the example scene in-process.
if(TARGET haze_viewer_tests AND TARGET haze_bake)
  target_link_libraries(haze_viewer_tests PRIVATE haze_bake)
endif()
