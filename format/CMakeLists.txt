# haze::format — the asset contract. Depends on no other haze module; the
# only module that includes OpenVDB.
file(GLOB HAZE_FORMAT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(haze_format STATIC ${HAZE_FORMAT_SOURCES})
add_library(haze::format ALIAS haze_format)
target_include_directories(haze_format PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(haze_format PRIVATE OpenVDB::openvdb OpenSSL::Crypto PkgConfig::SLEEF TBB::tbb nlohmann_json::nlohmann_json Threads::Threads)
haze_target_defaults(haze_format)

# The batched evaluation's kernels (src/kernels/lane_kernels.cpp), compiled
# once per ISA level into its own namespace; src/isa.cpp dispatches among
# them (include/haze/format/isa.h). Every compiler and sanitizer build keeps
# all levels, so the tests can run each one the CPU supports.
set(HAZE_ISA_LEVELS baseline)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64")
  list(APPEND HAZE_ISA_LEVELS x86_64_v3 x86_64_v4)
endif()
foreach(level IN LISTS HAZE_ISA_LEVELS)
  set(kernels haze_format_kernels_${level})
  add_library(${kernels} OBJECT ${CMAKE_CURRENT_SOURCE_DIR}/src/kernels/lane_kernels.cpp
                                ${CMAKE_CURRENT_SOURCE_DIR}/src/kernels/lobe_kernels.cpp)
  target_include_directories(${kernels} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/include ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(${kernels} PRIVATE PkgConfig::SLEEF)
  haze_target_defaults(${kernels})
  if(level STREQUAL "baseline")
    target_compile_definitions(${kernels} PRIVATE HAZE_ISA_NAMESPACE=isa_baseline HAZE_ISA_LEVEL=Baseline)
  elseif(level STREQUAL "x86_64_v3")
    target_compile_definitions(${kernels} PRIVATE HAZE_ISA_NAMESPACE=isa_x86_64_v3 HAZE_ISA_LEVEL=X86_64_V3)
    target_compile_options(${kernels} PRIVATE -march=x86-64-v3)
    target_compile_definitions(haze_format PRIVATE HAZE_HAVE_ISA_X86_64_V3)
  else()
    target_compile_definitions(${kernels} PRIVATE HAZE_ISA_NAMESPACE=isa_x86_64_v4 HAZE_ISA_LEVEL=X86_64_V4)
    target_compile_options(${kernels} PRIVATE -march=x86-64-v4)
    target_compile_definitions(haze_format PRIVATE HAZE_HAVE_ISA_X86_64_V4)
  endif()
  # Compare-and-select in the lane loops needs no FP traps; nothing reads the
  # FP exception flags or errno there.
  target_compile_options(${kernels} PRIVATE -fno-trapping-math -fno-math-errno)
  target_sources(haze_format PRIVATE $<TARGET_OBJECTS:${kernels}>)
endforeach()
# The lobe lane kernels repeat the scalar float lobe of light_integral.cpp
# operation by operation, for the same bits on every level: no contraction
# into FMA (the scalar form is compiled for the baseline, which has none).
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/kernels/lobe_kernels.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
# Their per-light preparation, compiled once.
target_sources(haze_format PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src/kernels/lobe_lanes.cpp)
# The lobe kernels' cubature loops vectorise only when sqrt need not set errno.
# No contraction there either, whatever -march the build adds: the lane kernels
# (above) repeat its float operations bit for bit.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/light_integral.cpp PROPERTIES COMPILE_OPTIONS "-fno-math-errno;-ffp-contract=off")
