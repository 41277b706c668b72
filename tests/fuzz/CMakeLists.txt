# libFuzzer targets (the `fuzz` preset; .ci/fuzz runs them). Only clang has
# libFuzzer: the whole project must be built with clang and
# -fsanitize=fuzzer-no-link so the loaders are instrumented for coverage.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "HAZE_BUILD_FUZZERS needs clang (libFuzzer); use `cmake --preset fuzz`")
endif()

# haze_fuzz_target(<name> <libraries>...): tests/fuzz/fuzz_<name>.cpp -> fuzz_<name>.
function(haze_fuzz_target name)
  add_executable(fuzz_${name} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_${name}.cpp)
  target_link_libraries(fuzz_${name} PRIVATE ${ARGN})
  target_include_directories(fuzz_${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/..)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  haze_target_defaults(fuzz_${name})
endfunction()

haze_fuzz_target(field_reader haze_format)
haze_fuzz_target(gltf_loader haze_scene)
haze_fuzz_target(exr_reader haze_view_image)
if(EXISTS ${CMAKE_SOURCE_DIR}/baker/include/haze/bake/job_manifest.h AND TARGET haze_bake)
  haze_fuzz_target(bake_manifest haze_bake)
endif()
