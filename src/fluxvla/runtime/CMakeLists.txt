# fluxvla::runtime — robot-side runtime: trajectory post-processing (and, as they land, the
# inference runner, chunk scheduling, RTC alignment, operators). Never depends on libtorch.
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
fluxvla_add_library(runtime
  SOURCES
    runtime.cc
    postprocess/jerk_filter.cc
    postprocess/jerk_profile.cc
    postprocess/joint_mpc.cc
    postprocess/joint_qp.cc
    postprocess/jointwise_post_processor.cc
    postprocess/post_process_options.cc
    postprocess/post_process_report.cc
    postprocess/postprocess.cc
    postprocess/trajectory.cc
  PUBLIC_LIBS fluxvla::core Eigen3::Eigen)
