# io benchmarks (Parquet decode vs pyarrow; video random access vs PyAV).
add_executable(parquet_decode_bench parquet_decode_bench.cc)
target_link_libraries(parquet_decode_bench PRIVATE fluxvla::io)
fluxvla_project_target(parquet_decode_bench)
include(${CMAKE_CURRENT_SOURCE_DIR}/video.cmake)
