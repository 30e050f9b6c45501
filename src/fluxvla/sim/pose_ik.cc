#include "fluxvla/sim/pose_ik.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::sim {

EefPose site_pose(const mjData* data, int site) {
  EefPose p;
  for (int i = 0; i < 3; ++i) p.pos[i] = data->site_xpos[3 * site + i];
  mju_mat2Quat(p.quat.data(), data->site_xmat + 9 * site);
  return p;
}

PoseIk::PoseIk(const mjModel* model, const std::vector<std::string>& joints, const std::string& site,
               std::vector<double> home, const std::string& what)
    : model_(model), scratch_(make_data(model)), home_(std::move(home)) {
  if (joints.empty() || joints.size() > static_cast<size_t>(kMaxJoints))
    throw InvalidArgument(
        fmt::format("{}: IK chains have 1 to {} joints, got {}", what, kMaxJoints, joints.size()));
  if (home_.size() != joints.size())
    throw InvalidArgument(fmt::format("{}: {} home values for {} joints", what, home_.size(), joints.size()));
  for (const std::string& name : joints) {
    const int j = require_id(model, mjOBJ_JOINT, name, what);
    qpos_adr_.push_back(model->jnt_qposadr[j]);
    dof_adr_.push_back(model->jnt_dofadr[j]);
    lower_.push_back(model->jnt_limited[j] ? model->jnt_range[2 * j] : -1e9);
    upper_.push_back(model->jnt_limited[j] ? model->jnt_range[2 * j + 1] : 1e9);
  }
  site_ = require_id(model, mjOBJ_SITE, site, what);
  const size_t n = joints.size();
  q_.resize(n);
  jacp_.resize(3 * static_cast<size_t>(model->nv));
  jacr_.resize(3 * static_cast<size_t>(model->nv));
  J_.resize(6, static_cast<Eigen::Index>(n));
  pinv_.resize(static_cast<Eigen::Index>(n), 6);
  dq_.resize(static_cast<Eigen::Index>(n));
  to_home_.resize(static_cast<Eigen::Index>(n));
}

const std::vector<double>& PoseIk::solve(const mjData* data, const EefPose& goal, int iterations,
                                         double rotation_weight) {
  mjData* s = scratch_.get();
  mju_copy(s->qpos, data->qpos, model_->nq);
  const int n = num_joints();
  for (int i = 0; i < n; ++i) q_[static_cast<size_t>(i)] = data->qpos[qpos_adr_[static_cast<size_t>(i)]];
  constexpr double kLambda2 = 0.05 * 0.05;
  Eigen::Matrix<double, 6, 1> err;
  for (int it = 0; it < iterations; ++it) {
    for (int i = 0; i < n; ++i) s->qpos[qpos_adr_[static_cast<size_t>(i)]] = q_[static_cast<size_t>(i)];
    mj_kinematics(model_, s);
    mj_comPos(model_, s);
    const EefPose cur = site_pose(s, site_);
    for (int i = 0; i < 3; ++i) err(i) = goal.pos[i] - cur.pos[i];
    double local[3];
    mju_subQuat(local, goal.quat.data(), cur.quat.data());  // in the site's frame
    double R[9];
    mju_quat2Mat(R, cur.quat.data());
    for (int i = 0; i < 3; ++i)
      err(3 + i) =
          rotation_weight * (R[3 * i] * local[0] + R[3 * i + 1] * local[1] + R[3 * i + 2] * local[2]);
    mj_jacSite(model_, s, jacp_.data(), jacr_.data(), site_);  // row-major 3 x nv each
    for (int i = 0; i < n; ++i) {
      const int dof = dof_adr_[static_cast<size_t>(i)];
      for (int r = 0; r < 3; ++r) {
        J_(r, i) = jacp_[static_cast<size_t>(r * model_->nv + dof)];
        J_(3 + r, i) = rotation_weight * jacr_[static_cast<size_t>(r * model_->nv + dof)];
      }
    }
    Eigen::Matrix<double, 6, 6> JJt = J_ * J_.transpose();
    JJt.diagonal().array() += kLambda2;
    const Eigen::Matrix<double, 6, 6> inverse = JJt.inverse();
    pinv_.noalias() = J_.transpose() * inverse;
    dq_.noalias() = pinv_ * err;
    for (int i = 0; i < n; ++i) to_home_(i) = home_[static_cast<size_t>(i)] - q_[static_cast<size_t>(i)];
    // The null-space pull, but not in the last iteration: the damped pseudo-inverse leaks a little
    // of it into the task space, and the last step must only correct the pose (else a zero
    // delta would walk the end effector away step after step).
    if (it + 1 < iterations) {
      const Eigen::Matrix<double, 6, 1> projected = J_ * to_home_;
      dq_.noalias() += 0.05 * to_home_;
      dq_.noalias() -= 0.05 * (pinv_ * projected);
    }
    const double biggest = dq_.cwiseAbs().maxCoeff();
    if (biggest > 0.3) dq_ *= 0.3 / biggest;
    for (int i = 0; i < n; ++i) {
      q_[static_cast<size_t>(i)] = std::clamp(q_[static_cast<size_t>(i)] + dq_(i),
                                              lower_[static_cast<size_t>(i)], upper_[static_cast<size_t>(i)]);
    }
  }
  return q_;
}

}  // namespace fluxvla::sim
