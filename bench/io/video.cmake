# Video random-access decode benchmark (bench/io/video_bench.py drives it next to PyAV).
add_executable(video_decode_bench ${CMAKE_CURRENT_LIST_DIR}/video_decode_bench.cc)
target_link_libraries(video_decode_bench PRIVATE fluxvla::io)
fluxvla_project_target(video_decode_bench)
set_target_properties(video_decode_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench/io)
