# data benchmarks (LeRobot random-access samples vs pyarrow + PyAV as LeRobot reads them).
add_executable(lerobot_sample_bench lerobot_sample_bench.cc)
target_link_libraries(lerobot_sample_bench PRIVATE fluxvla::data)
fluxvla_project_target(lerobot_sample_bench)

# pi0-style sample pipeline (the loop of `fluxvla data bench`, keeping digests / a dump of the timed
# batches for bench/data/pipeline_bench.py's comparison with its Python baseline).
add_executable(pipeline_sample_bench pipeline_sample_bench.cc)
target_link_libraries(pipeline_sample_bench PRIVATE fluxvla::data)
fluxvla_project_target(pipeline_sample_bench)
