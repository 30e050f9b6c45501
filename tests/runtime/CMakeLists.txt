# Runtime layer tests (no libtorch). Post-processing tests mirror src/fluxvla/runtime/postprocess.
foreach(name jerk_profile joint_qp joint_mpc jerk_filter jointwise_post_processor post_process_options trajectory postprocess)
  fluxvla_add_test(runtime_postprocess_${name}_test
    SOURCES postprocess/${name}_test.cc
    LIBS fluxvla::runtime
    LABELS runtime TIMEOUT 120)
endforeach()
foreach(name rtc chunk_schedule sensor_sync runner operator)
  fluxvla_add_test(runtime_${name}_test
    SOURCES ${name}_test.cc
    LIBS fluxvla::runtime
    LABELS runtime TIMEOUT 120)
endforeach()
foreach(name jerk_profile joint_qp joint_mpc jerk_filter jointwise_post_processor post_process_options trajectory postprocess)
  set_property(GLOBAL APPEND PROPERTY FLUXVLA_ROBOT_SIDE_TESTS runtime_postprocess_${name}_test)
endforeach()
set_property(GLOBAL APPEND PROPERTY FLUXVLA_ROBOT_SIDE_TESTS
  runtime_rtc_test runtime_chunk_schedule_test runtime_sensor_sync_test runtime_runner_test runtime_operator_test
  rtc_schedule_probe)
# Driven by tests/interop/test_rtc_alignment.py (random schedules vs a numpy reimplementation).
add_executable(rtc_schedule_probe rtc_schedule_probe.cc)
target_link_libraries(rtc_schedule_probe PRIVATE fluxvla::runtime)
fluxvla_project_target(rtc_schedule_probe)
