fluxvla_add_test(train_store_test SOURCES train_store_test.cc LIBS fluxvla::train LABELS train)

# Tool the Python reference test drives (tests/interop/test_train_metrics.py).
add_executable(metrics_tool tools/metrics_tool.cc)
target_link_libraries(metrics_tool PRIVATE fluxvla::train)
fluxvla_project_target(metrics_tool)
