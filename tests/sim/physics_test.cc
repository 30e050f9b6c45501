// Physics sanity: resting objects stay put for 10 s, the arm holds its pose under a zero delta
// action, a grasped cube stays in the hand, and the control period is 25 physics steps.
#include <cmath>

#include "fluxvla/sim/tabletop_env.h"
#include "sim_test_util.h"

namespace fluxvla::sim {
namespace {

class PhysicsTest : public fluxvla::testing::FluxvlaTest {};

TEST_F(PhysicsTest, RestingObjectsDoNotDriftOrJumpOverTenSeconds) {
  for (const std::string name : {"cylinder_in_bin", "stack_blocks"}) {
    SCOPED_TRACE(name);
    const auto task = testing::shipped(name);
    auto env = task->make_env(testing::no_cameras());
    env->reset(7);
    const std::vector<double> start = env->part_poses();
    std::vector<double> a(env->info().action_dim, 0.0);
    a.back() = -1;  // gripper open, arm still
    double worst_jump = 0;
    std::vector<double> previous = start;
    for (int t = 0; t < 200; ++t) {  // 200 control steps = 10 s
      env->step(a);
      const std::vector<double> now = env->part_poses();
      for (size_t i = 0; i < now.size(); i += 7) {
        worst_jump = std::max(worst_jump, std::hypot(now[i] - previous[i], now[i + 1] - previous[i + 1],
                                                     now[i + 2] - previous[i + 2]));
      }
      previous = now;
    }
    const std::vector<double> end = env->part_poses();
    for (size_t i = 0; i < end.size(); i += 7) {
      EXPECT_LT(std::hypot(end[i] - start[i], end[i + 1] - start[i + 1], end[i + 2] - start[i + 2]), 1e-3)
          << "part " << i / 7 << " drifted";
    }
    EXPECT_LT(worst_jump, 1e-4) << "largest move of a part in one control step";
  }
}

TEST_F(PhysicsTest, TheArmHoldsItsPoseUnderAZeroDelta) {
  const auto task = testing::shipped("lift_cube");
  auto env = task->make_env(testing::no_cameras());
  env->reset(1);
  auto& controller = dynamic_cast<TabletopEnv&>(*env).controller();
  const EefPose start = controller.grip_pose(env->data());
  std::vector<double> a(7, 0.0);
  a[6] = -1;
  for (int t = 0; t < 100; ++t) env->step(a);  // 5 s
  const EefPose end = controller.grip_pose(env->data());
  EXPECT_LT(std::hypot(end.pos[0] - start.pos[0], end.pos[1] - start.pos[1], end.pos[2] - start.pos[2]),
            2e-3);
  EXPECT_EQ(env->steps(), 100);
  EXPECT_DOUBLE_EQ(env->time_s(), 5.0);
}

TEST_F(PhysicsTest, AGraspedCubeStaysInTheHand) {
  const auto task = testing::shipped("lift_cube");
  auto env = task->make_env(testing::no_cameras());
  env->reset(2);
  auto expert = env->make_expert({});
  std::vector<double> a(7);
  bool lifted = false;
  for (int t = 0; t < 120 && !lifted; ++t) {
    ASSERT_TRUE(expert->act(*env, a.data()));
    lifted = env->step(a).success;
  }
  ASSERT_TRUE(lifted);
  const auto cube_z = [&] { return env->part_poses()[2]; };
  const double z0 = cube_z();
  std::fill(a.begin(), a.end(), 0.0);
  a[6] = 1;                                   // keep closing
  for (int t = 0; t < 60; ++t) env->step(a);  // 3 s holding still
  EXPECT_NEAR(cube_z(), z0, 5e-3);
  EXPECT_TRUE(env->success());
}

}  // namespace
}  // namespace fluxvla::sim
