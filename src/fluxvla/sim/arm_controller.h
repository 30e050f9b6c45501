// ArmController: turns policy actions into servo targets of one arm with a parallel gripper.
//
// Action interfaces (ActionSpace):
//   kDeltaEef       7-D [dx, dy, dz, drx, dry, drz, gripper] in [-1, 1] (LIBERO / robosuite
//                   OSC_POSE scaling: +-1 -> +-0.05 m and +-0.5 rad per control step, world frame;
//                   the goal is the current grip-site pose moved by the delta). gripper: -1 open,
//                   +1 closed. Solved by damped least-squares IK on the arm's joints (pose_ik.h:
//                   a few Gauss-Newton iterations on a scratch mjData, a weak pull toward the
//                   home posture in the null space) into the joint servos' targets.
//   kJointPosition  8-D [q1..q7 (rad, absolute), gripper in [-1, 1]].
// Values outside [-1, 1] (delta and gripper) are clipped and counted (num_clipped()); joint
// targets are clipped to the joint ranges; a non-finite action is an InvalidArgument.
// The arm is found by name (panda_arm.h naming with its prefix): joint1..7, act1..7, gripper,
// grip site, finger_left / finger_right.
// Allocation: construction allocates (the scratch mjData); apply() and observe() do not.
// Thread-safety: one controller per mjData (environment), one thread.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "fluxvla/sim/mujoco_handles.h"
#include "fluxvla/sim/pose_ik.h"

namespace fluxvla::sim {

enum class ActionSpace { kDeltaEef, kJointPosition };

// 7 for kDeltaEef, 8 for kJointPosition.
int action_dim(ActionSpace space);
const char* to_string(ActionSpace space);

class ArmController {
 public:
  static constexpr double kMaxDeltaPos = 0.05;  // m per step at |a| = 1
  static constexpr double kMaxDeltaRot = 0.5;   // rad per step at |a| = 1

  ArmController(const mjModel* model, const std::string& prefix, const std::array<double, 7>& home);

  // Writes the servo targets for `action` (length action_dim(space)) into data->ctrl.
  void apply(ActionSpace space, const double* action, mjData* data);

  // Solves IK for the grip site to reach `goal` starting from the configuration in `data`
  // (used by apply() and to place the arm at reset); returns the joint solution.
  std::array<double, 7> solve_ik(const mjData* data, const EefPose& goal, int iterations = 4);

  // Sets qpos / qvel / ctrl of the arm to `q` (rest) and the gripper to `opening` (0..1).
  void set_configuration(const std::array<double, 7>& q, double opening, mjData* data) const;

  EefPose grip_pose(const mjData* data) const;
  // Finger opening of each finger (m, 0 = closed).
  std::array<double, 2> finger_positions(const mjData* data) const;
  std::array<double, 7> joint_positions(const mjData* data) const;
  // LIBERO's 8-D proprio state: grip position (3), grip orientation as a rotation vector (3),
  // finger positions (2).
  void proprio_state(const mjData* data, float* out8) const;

  int grip_site() const { return grip_site_; }
  int64_t num_clipped() const { return num_clipped_; }
  const std::array<int, 2>& pad_geoms() const { return pad_geoms_; }

 private:
  const mjModel* model_;
  PoseIk ik_;
  std::array<int, 7> qpos_adr_{}, dof_adr_{}, actuators_{};
  std::array<double, 7> lower_{}, upper_{};
  std::array<int, 2> finger_qpos_{}, finger_dof_{};
  std::array<int, 2> pad_geoms_{};
  int gripper_actuator_ = -1;
  int grip_site_ = -1;
  int64_t num_clipped_ = 0;
};

}  // namespace fluxvla::sim
