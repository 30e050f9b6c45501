// PoseIk: damped least-squares inverse kinematics of one site over a chain of hinge joints —
// the one IK every arm controller and expert uses (single Panda-style arm, each ALOHA arm).
//
// solve() runs Gauss-Newton steps on a scratch mjData (the caller's state is not touched):
//   e = [goal position - site position; rotation vector of (goal * site^-1) in world]
//   dq = J^T (J J^T + lambda^2 I)^-1 W e + (I - J^+ J) k (home - q),   |dq|_inf <= max_step
// (the null-space term in every iteration but the last, which only corrects the pose)
// with J the site's 6 x n Jacobian over the chain, W = diag(1, 1, 1, w_rot, w_rot, w_rot), then q
// clamped to the joint ranges. Units: m, rad. lambda = 0.05, k = 0.05, max_step = 0.3 rad.
// Chains of at most kMaxJoints (8) joints. Allocation: construction allocates (scratch mjData,
// Jacobian buffers); solve() does not (fixed-capacity Eigen matrices).
// Thread-safety: one instance per thread.
#pragma once

#include <Eigen/Dense>

#include <array>
#include <string>
#include <vector>

#include "fluxvla/sim/mujoco_handles.h"

namespace fluxvla::sim {

struct EefPose {
  std::array<double, 3> pos{};
  std::array<double, 4> quat{1, 0, 0, 0};  // w x y z
};

// The world pose of site `site` in `data` (positions must be current: mj_kinematics / mj_forward).
EefPose site_pose(const mjData* data, int site);

class PoseIk {
 public:
  // `joints`: the chain's hinge / slide joint names, base first; `home`: one value per joint (the
  // null-space target). Throws InvalidArgument naming an unknown joint or site.
  PoseIk(const mjModel* model, const std::vector<std::string>& joints, const std::string& site,
         std::vector<double> home, const std::string& what);

  // Joint values that bring the site to `goal` from `data`'s configuration. rotation_weight 0
  // solves for position only. Returns a reference to an internal buffer (valid until the next call).
  const std::vector<double>& solve(const mjData* data, const EefPose& goal, int iterations = 4,
                                   double rotation_weight = 1.0);

  int num_joints() const { return static_cast<int>(qpos_adr_.size()); }
  const std::vector<int>& qpos_adr() const { return qpos_adr_; }
  const std::vector<int>& dof_adr() const { return dof_adr_; }
  double lower(int i) const { return lower_[static_cast<size_t>(i)]; }
  double upper(int i) const { return upper_[static_cast<size_t>(i)]; }
  int site() const { return site_; }

 private:
  const mjModel* model_;
  DataPtr scratch_;
  std::vector<int> qpos_adr_, dof_adr_;
  std::vector<double> lower_, upper_, home_, q_;
  std::vector<double> jacp_, jacr_;
  // Fixed maximum sizes (chains of up to kMaxJoints joints): Eigen keeps them on the stack.
  using Jacobian = Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::ColMajor, 6, 8>;
  using Pseudoinverse = Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::ColMajor, 8, 6>;
  using JointVector = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, 8, 1>;
  Jacobian J_;
  Pseudoinverse pinv_;
  JointVector dq_, to_home_;
  int site_ = -1;

 public:
  static constexpr int kMaxJoints = 8;
};

}  // namespace fluxvla::sim
