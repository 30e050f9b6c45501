// The scripted expert of TabletopTask: an end-effector waypoint state machine per expert step,
// replanned from privileged state (object and fixture poses) when it enters a phase, and
// continuously toward a moving target while carrying.
//
// pick_place / lift: approach (10 cm above the object, gripper open, yaw aligned with the
// object's faces) -> descend (grip site at the object's centre, at least 2.6 cm above the table)
// -> close (0.4 s) -> lift (to the carry height) -> transport (above the target) -> lower (the
// object just above the target's surface) -> release (0.3 s) -> retreat (8 cm up). lift ends
// after lifting. open_drawer: approach above the handle -> descend -> close -> pull along the
// drawer's axis by 90% of its travel -> release -> retreat. A grasp that misses (the pads do not
// both touch the object after closing) or slips while lifting starts the step over from the
// approach, at most twice.
// The action is proportional to the waypoint error (deadbeat at 60% per step, at most 0.6 of the
// delta range) and the orientation error; each phase has a step budget, after which the expert
// gives up (act() returns false) and the episode counts as failed.
#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/sim/predicates.h"
#include "fluxvla/sim/tabletop_env.h"

namespace fluxvla::sim {

namespace {

enum class Phase {
  kApproach,
  kDescend,
  kClose,
  kLift,
  kTransport,
  kLower,
  kRelease,
  kRetreat,
  kPull,
  kDone,
};

const char* phase_name(Phase p) {
  switch (p) {
    case Phase::kApproach: return "approach";
    case Phase::kDescend: return "descend";
    case Phase::kClose: return "close";
    case Phase::kLift: return "lift";
    case Phase::kTransport: return "transport";
    case Phase::kLower: return "lower";
    case Phase::kRelease: return "release";
    case Phase::kRetreat: return "retreat";
    case Phase::kPull: return "pull";
    case Phase::kDone: return "done";
  }
  return "?";
}

double wrap_angle(double a) {
  while (a > M_PI) a -= 2 * M_PI;
  while (a < -M_PI) a += 2 * M_PI;
  return a;
}

// The hand's current yaw in grip_down_quat's convention (its y axis is (-sin yaw, cos yaw, 0)).
double hand_yaw(const EefPose& grip) {
  double R[9];
  mju_quat2Mat(R, grip.quat.data());
  return std::atan2(-R[1], R[4]);
}

// Among the yaws `base + k * symmetry` (the grasps that are equivalent for the part), the one the
// wrist reaches with the smallest turn while keeping joint 7 at least 0.35 rad inside its range
// (the hand turns about world -z, so joint 7 moves by minus the yaw change).
double reachable_yaw(const TabletopEnv& env, double base, double symmetry) {
  const EefPose grip = env.controller().grip_pose(env.data());
  const double now = hand_yaw(grip);
  const double q7 = env.controller().joint_positions(env.data())[6];
  const int j7 = require_id(env.model(), mjOBJ_JOINT, "robot/joint7", "expert");
  const double lo = env.model()->jnt_range[2 * j7] + 0.35, hi = env.model()->jnt_range[2 * j7 + 1] - 0.35;
  double best = now, best_cost = 1e9;
  for (int k = -8; k <= 8; ++k) {
    const double candidate = base + k * symmetry;
    const double turn = wrap_angle(candidate - now);
    const double q7_after = q7 - turn;
    const double cost = std::fabs(turn) + (q7_after < lo || q7_after > hi ? 100.0 : 0.0);
    if (cost < best_cost) {
      best_cost = cost;
      best = now + turn;
    }
  }
  return best;
}

constexpr double kApproachHeight = 0.10;
constexpr double kMinGraspZ = 0.026;
constexpr double kCarryZ = 0.18;

class TabletopExpert final : public Expert {
 public:
  TabletopExpert(const TabletopEnv& env, const ExpertOptions& options)
      : options_(options), rng_(options.seed) {
    (void)env;
  }

  std::string phase() const override {
    if (phase_ == Phase::kDone) return "done";
    return fmt::format("step {} {}", step_, phase_name(phase_));
  }

  bool act(Env& base, double* action) override {
    auto& env = static_cast<TabletopEnv&>(base);
    const auto& steps = env.task().expert;
    if (!started_) {
      started_ = true;
      enter(env, Phase::kApproach);
    }
    if (phase_ != Phase::kDone) track_moving_target(env);
    const EefPose grip = env.controller().grip_pose(env.data());
    double err[3];
    for (int i = 0; i < 3; ++i) err[i] = waypoint_[i] - grip.pos[i];
    const double dist = std::sqrt(err[0] * err[0] + err[1] * err[1] + err[2] * err[2]);
    double rot[3];
    rotation_error(grip, rot);
    const double rot_err = std::sqrt(rot[0] * rot[0] + rot[1] * rot[1] + rot[2] * rot[2]);
    ++phase_steps_;
    const bool arrived = dist < tolerance_ && rot_err < 0.06;
    switch (phase_) {
      case Phase::kApproach:
        if (arrived) enter(env, Phase::kDescend);
        break;
      case Phase::kDescend:
        if (arrived)
          enter(env, steps[step_].kind == ExpertStepKind::kOpenDrawer ? Phase::kClose : Phase::kClose);
        break;
      case Phase::kClose:
        if (phase_steps_ >= 8) {
          if (steps[step_].kind == ExpertStepKind::kOpenDrawer)
            enter(env, Phase::kPull);
          else if (holding(env))
            enter(env, Phase::kLift);
          else if (!retry(env))
            return false;
        }
        break;
      case Phase::kLift:
        if (!holding(env)) {  // slipped out: open, go back above it and grasp again
          if (!retry(env)) return false;
        } else if (arrived) {
          if (steps[step_].kind == ExpertStepKind::kLift)
            next_step(env);
          else
            enter(env, Phase::kTransport);
        }
        break;
      case Phase::kTransport:
        if (!holding(env)) {
          if (!retry(env)) return false;
        } else if (arrived) {
          enter(env, Phase::kLower);
        }
        break;
      case Phase::kLower:
        if (arrived) enter(env, Phase::kRelease);
        break;
      case Phase::kPull:
        if (arrived) enter(env, Phase::kRelease);
        break;
      case Phase::kRelease:
        if (phase_steps_ >= 6) enter(env, Phase::kRetreat);
        break;
      case Phase::kRetreat:
        if (arrived || phase_steps_ >= 12) next_step(env);
        break;
      case Phase::kDone: break;
    }
    if (phase_ != Phase::kDone && phase_steps_ > budget_) return false;
    // Recompute the error against the (possibly new) waypoint.
    for (int i = 0; i < 3; ++i) err[i] = waypoint_[i] - grip.pos[i];
    rotation_error(grip, rot);
    const double gain = 0.6 / ArmController::kMaxDeltaPos;
    for (int i = 0; i < 3; ++i) action[i] = std::clamp(gain * err[i], -max_speed_, max_speed_);
    for (int i = 0; i < 3; ++i)
      action[3 + i] = std::clamp(0.8 * rot[i] / ArmController::kMaxDeltaRot, -0.5, 0.5);
    if (phase_ == Phase::kDone) {
      for (int i = 0; i < 6; ++i) action[i] = 0;
    }
    if (options_.action_noise > 0) {
      for (int i = 0; i < 6; ++i)
        action[i] = std::clamp(action[i] + options_.action_noise * rng_.normal(), -1.0, 1.0);
    }
    action[6] = gripper_;
    return true;
  }

 private:
  void rotation_error(const EefPose& grip, double* out) const {
    const auto want = grip_down_quat(yaw_);
    double local[3];
    mju_subQuat(local, want.data(), grip.quat.data());
    double R[9];
    mju_quat2Mat(R, grip.quat.data());
    for (int i = 0; i < 3; ++i)
      out[i] = R[3 * i] * local[0] + R[3 * i + 1] * local[1] + R[3 * i + 2] * local[2];
  }

  std::array<double, 3> noisy(std::array<double, 3> p) {
    if (options_.waypoint_noise > 0) {
      for (double& x : p) x += options_.waypoint_noise * rng_.normal();
    }
    return p;
  }

  // Where the carried object goes on or into the target, for transport / lower.
  std::array<double, 3> place_point(const TabletopEnv& env, double above) const {
    const ExpertStepSpec& s = env.task().expert[step_];
    const auto t = env.body_pos(env.body(s.target));
    const double object_half = env.half_height(s.object);
    double surface = t[2] + env.top_height(s.target);
    if (const TaskFixtureSpec* f = env.fixture(s.target); f != nullptr && f->kind == FixtureKind::kBin) {
      surface = t[2] + 0.008 + 0.015;  // drop into the bin from just above its floor
    }
    const double z = surface + object_half + 0.012 + above;
    const double yaw = env.body_yaw(env.body(s.target));
    const double ox = s.offset[0] * std::cos(yaw) - s.offset[1] * std::sin(yaw);
    const double oy = s.offset[0] * std::sin(yaw) + s.offset[1] * std::cos(yaw);
    return {t[0] + ox, t[1] + oy, std::max(z, kMinGraspZ)};
  }

  void track_moving_target(const TabletopEnv& env) {
    const ExpertStepSpec& s = env.task().expert[step_];
    if (s.target.empty() || !env.is_fixture(s.target) || env.fixture(s.target)->motion.amplitude <= 0) return;
    if (phase_ == Phase::kTransport) waypoint_ = place_point(env, carry_z_ - place_point(env, 0)[2]);
    if (phase_ == Phase::kLower || phase_ == Phase::kRelease) {
      const auto p = place_point(env, 0);
      waypoint_[0] = p[0];
      waypoint_[1] = p[1];
    }
  }

  void enter(const TabletopEnv& env, Phase p) {
    phase_ = p;
    phase_steps_ = 0;
    const ExpertStepSpec& s = env.task().expert[step_];
    const EefPose grip = env.controller().grip_pose(env.data());
    tolerance_ = 0.008;
    max_speed_ = 0.6;
    budget_ = 60;
    switch (p) {
      case Phase::kApproach: {
        gripper_ = -1;
        if (s.kind == ExpertStepKind::kOpenDrawer) {
          gripper_ = 0;  // half open (2 cm a finger): the bar is thin and the cabinet is close
          const int site = env.drawer_handle_site(s.object);
          const double* h = env.data()->site_xpos + 3 * site;
          // The bar lies along the drawer's y axis: the fingers close along its x axis.
          yaw_ = reachable_yaw(env, env.body_yaw(env.body(s.object)) + M_PI / 2, M_PI);
          waypoint_ = noisy({h[0], h[1], h[2] + kApproachHeight});
        } else {
          const int b = env.body(s.object);
          const auto o = env.body_pos(b);
          const TaskObjectSpec* spec = env.object(s.object);
          yaw_ = spec != nullptr && spec->shape == ObjectShape::kBox
                     ? reachable_yaw(env, env.body_yaw(b), M_PI / 2)
                     : hand_yaw(env.controller().grip_pose(env.data()));
          waypoint_ = noisy({o[0], o[1], o[2] + kApproachHeight});
        }
        budget_ = 80;
        tolerance_ = 0.01;
        break;
      }
      case Phase::kDescend: {
        if (s.kind == ExpertStepKind::kOpenDrawer) {
          const double* h = env.data()->site_xpos + 3 * env.drawer_handle_site(s.object);
          waypoint_ = {h[0], h[1], h[2]};
        } else {
          const auto o = env.body_pos(env.body(s.object));
          waypoint_ = {o[0], o[1], std::max(o[2], kMinGraspZ)};
        }
        max_speed_ = 0.4;
        tolerance_ = 0.006;
        break;
      }
      case Phase::kClose:
        gripper_ = 1;
        waypoint_ = grip.pos;
        break;
      case Phase::kLift: {
        carry_z_ = kCarryZ;
        if (!s.target.empty()) carry_z_ = std::max(kCarryZ, place_point(env, 0)[2] + 0.08);
        waypoint_ = {grip.pos[0], grip.pos[1], carry_z_};
        max_speed_ = 0.5;
        tolerance_ = 0.012;
        break;
      }
      case Phase::kTransport: {
        const auto t = place_point(env, 0);
        waypoint_ = noisy({t[0], t[1], carry_z_});
        max_speed_ = 0.45;
        budget_ = 100;
        tolerance_ = 0.012;
        break;
      }
      case Phase::kLower:
        waypoint_ = place_point(env, 0);
        max_speed_ = 0.35;
        tolerance_ = 0.008;
        break;
      case Phase::kPull: {
        // Along the drawer's -x axis (toward the robot) by 90% of the slide's travel.
        const int j = env.drawer_slide_joint(s.object);
        const double travel =
            env.model()->jnt_range[2 * j + 1] - env.data()->qpos[env.model()->jnt_qposadr[j]];
        const double yaw = env.body_yaw(env.body(s.object));
        waypoint_ = {grip.pos[0] - 0.9 * travel * std::cos(yaw), grip.pos[1] - 0.9 * travel * std::sin(yaw),
                     grip.pos[2]};
        max_speed_ = 0.3;
        tolerance_ = 0.01;
        budget_ = 80;
        break;
      }
      case Phase::kRelease:
        gripper_ = -1;
        waypoint_ = grip.pos;
        break;
      case Phase::kRetreat:
        waypoint_ = {grip.pos[0], grip.pos[1], grip.pos[2] + 0.08};
        tolerance_ = 0.015;
        break;
      case Phase::kDone: waypoint_ = grip.pos; break;
    }
  }

  // Both finger pads touch the step's object.
  bool holding(const TabletopEnv& env) const {
    const int b = env.body(env.task().expert[step_].object);
    const auto& pads = env.controller().pad_geoms();
    return geom_touches_body(env.model(), env.data(), pads[0], b) &&
           geom_touches_body(env.model(), env.data(), pads[1], b);
  }

  // A missed or lost grasp: start the step over (at most kMaxRetries times per step).
  bool retry(const TabletopEnv& env) {
    if (++retries_ > kMaxRetries) return false;
    enter(env, Phase::kApproach);
    return true;
  }

  void next_step(const TabletopEnv& env) {
    if (step_ + 1 >= env.task().expert.size()) {
      enter(env, Phase::kDone);
      return;
    }
    ++step_;
    retries_ = 0;
    enter(env, Phase::kApproach);
  }

  ExpertOptions options_;
  Rng rng_;
  bool started_ = false;
  size_t step_ = 0;
  Phase phase_ = Phase::kApproach;
  int phase_steps_ = 0, budget_ = 60, retries_ = 0;
  static constexpr int kMaxRetries = 2;
  std::array<double, 3> waypoint_{};
  double yaw_ = 0, gripper_ = -1, tolerance_ = 0.008, max_speed_ = 0.6, carry_z_ = kCarryZ;
};

}  // namespace

std::unique_ptr<Expert> TabletopEnv::make_expert(const ExpertOptions& options) const {
  return std::make_unique<TabletopExpert>(*this, options);
}

}  // namespace fluxvla::sim
