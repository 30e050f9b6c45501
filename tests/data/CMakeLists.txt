foreach(name episode_index info stats)
  fluxvla_add_test(data_lerobot_${name}_test SOURCES lerobot/${name}_test.cc LIBS fluxvla::data LABELS data)
endforeach()

# Tool the Python reference tests drive (tests/interop/test_lerobot_writer.py).
add_executable(lerobot_write_tool tools/lerobot_write_tool.cc)
target_link_libraries(lerobot_write_tool PRIVATE fluxvla::data)
fluxvla_project_target(lerobot_write_tool)
