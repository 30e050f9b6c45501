# fluxvla::runtime — robot-side runtime: the deployment runner, chunk scheduling, RTC alignment,
# the Policy and Operator contracts, sensor synchronization and trajectory post-processing.
# Never depends on libtorch.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
fluxvla_add_library(runtime
  SOURCES
    chunk_schedule.cc
    operator.cc
    policy.cc
    rtc.cc
    runner.cc
    runtime.cc
    sensor_sync.cc
    postprocess/jerk_filter.cc
    postprocess/jerk_profile.cc
    postprocess/joint_mpc.cc
    postprocess/joint_qp.cc
    postprocess/jointwise_post_processor.cc
    postprocess/post_process_options.cc
    postprocess/post_process_report.cc
    postprocess/postprocess.cc
    postprocess/trajectory.cc
  PUBLIC_LIBS fluxvla::core Eigen3::Eigen Threads::Threads)
