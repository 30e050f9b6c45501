#include "fluxvla/sim/arm_controller.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/sim/panda_arm.h"

namespace fluxvla::sim {

int action_dim(ActionSpace space) { return space == ActionSpace::kDeltaEef ? 7 : 8; }

const char* to_string(ActionSpace space) {
  return space == ActionSpace::kDeltaEef ? "delta_eef" : "joint_position";
}

namespace {

std::vector<std::string> arm_joints(const std::string& prefix) {
  std::vector<std::string> j;
  for (int i = 0; i < 7; ++i) j.push_back(fmt::format("{}joint{}", prefix, i + 1));
  return j;
}

}  // namespace

ArmController::ArmController(const mjModel* model, const std::string& prefix,
                             const std::array<double, 7>& home)
    : model_(model),
      ik_(model, arm_joints(prefix), prefix + "grip", std::vector<double>(home.begin(), home.end()),
          fmt::format("arm '{}'", prefix)) {
  const std::string what = fmt::format("arm '{}'", prefix);
  for (int i = 0; i < 7; ++i) {
    const int j = require_id(model, mjOBJ_JOINT, fmt::format("{}joint{}", prefix, i + 1), what);
    qpos_adr_[i] = model->jnt_qposadr[j];
    dof_adr_[i] = model->jnt_dofadr[j];
    lower_[i] = model->jnt_range[2 * j];
    upper_[i] = model->jnt_range[2 * j + 1];
    actuators_[i] = require_id(model, mjOBJ_ACTUATOR, fmt::format("{}act{}", prefix, i + 1), what);
  }
  for (int f = 0; f < 2; ++f) {
    const std::string side = f == 0 ? "left" : "right";
    const int j = require_id(model, mjOBJ_JOINT, prefix + "finger_" + side, what);
    finger_qpos_[f] = model->jnt_qposadr[j];
    finger_dof_[f] = model->jnt_dofadr[j];
    pad_geoms_[f] = require_id(model, mjOBJ_GEOM, prefix + "pad_" + side, what);
  }
  gripper_actuator_ = require_id(model, mjOBJ_ACTUATOR, prefix + "gripper", what);
  grip_site_ = require_id(model, mjOBJ_SITE, prefix + "grip", what);
}

EefPose ArmController::grip_pose(const mjData* data) const { return site_pose(data, grip_site_); }

std::array<double, 2> ArmController::finger_positions(const mjData* data) const {
  return {data->qpos[finger_qpos_[0]], data->qpos[finger_qpos_[1]]};
}

std::array<double, 7> ArmController::joint_positions(const mjData* data) const {
  std::array<double, 7> q{};
  for (int i = 0; i < 7; ++i) q[i] = data->qpos[qpos_adr_[i]];
  return q;
}

void ArmController::proprio_state(const mjData* data, float* out8) const {
  const EefPose p = grip_pose(data);
  const auto rv = rotation_vector(p.quat);
  const auto f = finger_positions(data);
  for (int i = 0; i < 3; ++i) out8[i] = static_cast<float>(p.pos[i]);
  for (int i = 0; i < 3; ++i) out8[3 + i] = static_cast<float>(rv[i]);
  out8[6] = static_cast<float>(f[0]);
  out8[7] = static_cast<float>(f[1]);
}

std::array<double, 7> ArmController::solve_ik(const mjData* data, const EefPose& goal, int iterations) {
  const std::vector<double>& q = ik_.solve(data, goal, iterations);
  std::array<double, 7> out{};
  std::copy(q.begin(), q.end(), out.begin());
  return out;
}

void ArmController::set_configuration(const std::array<double, 7>& q, double opening, mjData* data) const {
  for (int i = 0; i < 7; ++i) {
    data->qpos[qpos_adr_[i]] = q[i];
    data->qvel[dof_adr_[i]] = 0;
    data->ctrl[actuators_[i]] = q[i];
  }
  const double f = std::clamp(opening, 0.0, 1.0) * kPandaFingerOpen;
  for (int k = 0; k < 2; ++k) {
    data->qpos[finger_qpos_[k]] = f;
    data->qvel[finger_dof_[k]] = 0;
  }
  data->ctrl[gripper_actuator_] = f;
}

void ArmController::apply(ActionSpace space, const double* action, mjData* data) {
  const int n = action_dim(space);
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(action[i]))
      throw InvalidArgument(fmt::format("action[{}] = {}: not finite", i, action[i]));
  }
  auto clip = [this](double v) {
    if (v > 1.0 || v < -1.0) ++num_clipped_;
    return std::clamp(v, -1.0, 1.0);
  };
  const double grip = clip(action[n - 1]);
  // -1 open .. +1 closed -> finger target kPandaFingerOpen .. 0.
  data->ctrl[gripper_actuator_] = (1.0 - grip) / 2.0 * kPandaFingerOpen;
  std::array<double, 7> q{};
  if (space == ActionSpace::kJointPosition) {
    for (int i = 0; i < 7; ++i) q[i] = std::clamp(action[i], lower_[i], upper_[i]);
  } else {
    const EefPose cur = grip_pose(data);
    EefPose goal = cur;
    for (int i = 0; i < 3; ++i) goal.pos[i] += kMaxDeltaPos * clip(action[i]);
    std::array<double, 3> rv = {kMaxDeltaRot * clip(action[3]), kMaxDeltaRot * clip(action[4]),
                                kMaxDeltaRot * clip(action[5])};
    const double angle = std::sqrt(rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2]);
    if (angle > 1e-12) {
      const auto dq = quat_from_axis_angle({rv[0] / angle, rv[1] / angle, rv[2] / angle}, angle);
      goal.quat = quat_multiply(dq, cur.quat);  // a world-frame rotation applied to the current pose
    }
    q = solve_ik(data, goal);
  }
  for (int i = 0; i < 7; ++i) data->ctrl[actuators_[i]] = q[i];
}

}  // namespace fluxvla::sim
