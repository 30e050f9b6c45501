# Media-format tests of fluxvla::io (safetensors, npy, JPEG, video), included by CMakeLists.txt.
foreach(name atomic_file_writer jpeg mapped_file npy safetensors safetensors_checkpoint)
  fluxvla_add_test(io_${name}_test SOURCES ${CMAKE_CURRENT_LIST_DIR}/${name}_test.cc LIBS fluxvla::io LABELS io)
endforeach()
foreach(name video_concat video_decoder video_decoder_cache video_encoder)
  fluxvla_add_test(io_${name}_test SOURCES ${CMAKE_CURRENT_LIST_DIR}/${name}_test.cc LIBS fluxvla::io LABELS io)
endforeach()
# The helper the Python reference tests drive (tests/interop/test_{safetensors,npy,jpeg,video}.py).
add_executable(media_tool ${CMAKE_CURRENT_LIST_DIR}/tools/media_tool.cc)
target_link_libraries(media_tool PRIVATE fluxvla::io)
fluxvla_project_target(media_tool)
set_target_properties(media_tool PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests/io)
