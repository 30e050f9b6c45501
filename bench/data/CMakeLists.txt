# data benchmarks (LeRobot random-access samples vs pyarrow + PyAV as LeRobot reads them).
add_executable(lerobot_sample_bench lerobot_sample_bench.cc)
target_link_libraries(lerobot_sample_bench PRIVATE fluxvla::data)
fluxvla_project_target(lerobot_sample_bench)
