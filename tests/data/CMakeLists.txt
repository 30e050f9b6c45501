foreach(name episode_index info stats writer)
  fluxvla_add_test(data_lerobot_${name}_test SOURCES lerobot/${name}_test.cc LIBS fluxvla::data LABELS data)
endforeach()

# Tool the Python reference tests drive (tests/interop/test_lerobot_writer.py).
add_executable(lerobot_write_tool tools/lerobot_write_tool.cc)
target_link_libraries(lerobot_write_tool PRIVATE fluxvla::data)
fluxvla_project_target(lerobot_write_tool)

# Tokenizers (src/fluxvla/data/tokenizers): unit tests, and the tool tests/interop/test_tokenizers.py drives.
foreach(name action_bins byte_level_bpe pretokenizer sentencepiece_tokenizer unicode)
  fluxvla_add_test(data_tokenizers_${name}_test SOURCES tokenizers/${name}_test.cc LIBS fluxvla::data LABELS data)
endforeach()
target_link_libraries(data_tokenizers_sentencepiece_tokenizer_test PRIVATE sentencepiece_train sentencepiece)  # trains test models (no libtorch here)
add_executable(tokenizer_tool tools/tokenizer_tool.cc)
target_link_libraries(tokenizer_tool PRIVATE fluxvla::data)
fluxvla_project_target(tokenizer_tool)

# Sample pipeline (src/fluxvla/data/pipeline).
foreach(name pipeline_core pipeline_dataset)
  fluxvla_add_test(data_${name}_test SOURCES pipeline/${name}_test.cc LIBS fluxvla::data LABELS data)
endforeach()
# Tool tests/interop/test_image_ops.py drives (image kernels vs Pillow and numpy).
add_executable(image_op_tool tools/image_op_tool.cc)
target_link_libraries(image_op_tool PRIVATE fluxvla::data)
fluxvla_project_target(image_op_tool)
