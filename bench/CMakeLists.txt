# Benchmarks (bench/README.md): haze_bench, Google Benchmark micro-benchmarks
# of the per-point and per-sample kernels; haze-bench, the paper's
# configuration on examples/table and the scaling sweeps (bench/paper.sh).
# Both use the libraries' internal headers (projection.h, embree_ceiling.h, render_internal.h)
# on purpose: they time the pieces, not only the public API.
add_executable(haze_bench ${CMAKE_CURRENT_SOURCE_DIR}/micro_benchmarks.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/bench_scenes.cpp)
target_include_directories(haze_bench PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src ${CMAKE_SOURCE_DIR}/baker/src/bake
  ${CMAKE_SOURCE_DIR}/baker/src/scene ${CMAKE_SOURCE_DIR}/viewer/src ${CMAKE_SOURCE_DIR}/format/src)
target_link_libraries(haze_bench PRIVATE haze_bake haze_view benchmark::benchmark Threads::Threads)
haze_target_defaults(haze_bench)

add_executable(haze-bench
  ${CMAKE_CURRENT_SOURCE_DIR}/tools/haze_bench_main.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/bench_scenes.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/bench_report.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/src/bench_runs.cpp)
target_include_directories(haze-bench PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src
  ${CMAKE_SOURCE_DIR}/baker/src/bake ${CMAKE_SOURCE_DIR}/baker/src/scene ${CMAKE_SOURCE_DIR}/viewer/src)
target_link_libraries(haze-bench PRIVATE haze_bake haze_view nlohmann_json::nlohmann_json CLI11::CLI11 Threads::Threads)
haze_target_defaults(haze-bench)

# haze-reference-mis: the reference's airlight strategies at equal time (issue 16).
add_executable(haze-reference-mis ${CMAKE_CURRENT_SOURCE_DIR}/tools/reference_mis_main.cpp)
target_include_directories(haze-reference-mis PRIVATE ${CMAKE_SOURCE_DIR}/viewer/src)
target_link_libraries(haze-reference-mis PRIVATE haze_view Threads::Threads)
haze_target_defaults(haze-reference-mis)
