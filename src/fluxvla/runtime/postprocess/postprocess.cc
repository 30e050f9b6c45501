#include "fluxvla/runtime/postprocess/postprocess.h"

#include "fluxvla/runtime/postprocess/jerk_filter.h"
#include "fluxvla/runtime/postprocess/joint_mpc.h"
#include "fluxvla/runtime/postprocess/post_processor.h"

namespace fluxvla::postprocess {

void register_postprocess(Registry& registry) {
  registry.declare_category<PostProcessor>(
      "Trajectory post-processing between action denormalization and execution: joint MPC or jerk-limited "
      "filter, tracking or settle mode, optional stitching; discrete channels pass through.",
      "runtime");
  registry.add<PostProcessor, JerkLimitedFilter>(
      "JerkLimitedFilter",
      "Per-joint time-optimal jerk-limited online generator stepping waypoint to waypoint (v/a/j limits hold "
      "by "
      "construction); settle mode runs past the last waypoint and resamples with limits enforced.");
  registry.add<PostProcessor, JointMpc>(
      "JointMpc",
      "Per-joint MPC over the horizon: tracking + regularization (+ terminal/stop in settle mode), triple "
      "integrator, box limits on v/a/j; in-house Riccati interior-point QP solver, joints in parallel.");
}

}  // namespace fluxvla::postprocess
