# Benchmarks: each writes JSON and compares against an independent reference in the same run
# (see docs/benchmarks.md). Never timing assertions in tests.
add_subdirectory(io)

# Trajectory post-processing (C++ micro-benchmarks; the OSQP/Ruckig comparison in one run is
# bench/postprocess_compare.py, see docs/postprocessing.md).
add_executable(postprocess_bench postprocess_bench.cc)
target_link_libraries(postprocess_bench PRIVATE fluxvla::runtime benchmark::benchmark)
fluxvla_project_target(postprocess_bench)
add_subdirectory(data)
add_subdirectory(sim)
