#include "fluxvla/sim/aloha_task.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/sim/pose_ik.h"
#include "fluxvla/sim/predicates.h"

namespace fluxvla::sim {

namespace fs = std::filesystem;

namespace {

// gym-aloha's constants (gym_aloha/constants.py): the start pose of both arms and the puppet
// finger range the normalized gripper value maps to.
constexpr double kStartArmPose[16] = {0, -0.96, 1.16, 0, -0.3, 0, 0.02239, -0.02239,
                                      0, -0.96, 1.16, 0, -0.3, 0, 0.02239, -0.02239};
constexpr double kFingerOpen = 0.05800, kFingerClose = 0.01844;
constexpr double kControlPeriod = 0.02;  // gym-aloha DT
// The pinch point between the fingertips, in each gripper_link frame (measured from the finger
// meshes: their centres sit 0.0935 m along the gripper axis; the pads reach ~1 cm further).
constexpr double kPinchOffset = 0.135;

double unnormalize_finger(double x) { return x * (kFingerOpen - kFingerClose) + kFingerClose; }
double normalize_finger(double q) { return (q - kFingerClose) / (kFingerOpen - kFingerClose); }

const char* const kArms[2] = {"vx300s_left", "vx300s_right"};
const char* const kArmJoints[6] = {"waist",        "shoulder",    "elbow",
                                   "forearm_roll", "wrist_angle", "wrist_rotate"};

std::vector<std::string> arm_joint_names(int arm) {
  std::vector<std::string> out;
  for (const char* j : kArmJoints) out.push_back(fmt::format("{}/{}", kArms[arm], j));
  return out;
}

// A rotation whose columns are the frame's axes x, y, z (world), as a quaternion.
std::array<double, 4> quat_from_axes(const std::array<double, 3>& x, const std::array<double, 3>& y) {
  const std::array<double, 3> z = {x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2],
                                   x[0] * y[1] - x[1] * y[0]};
  const double R[9] = {x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]};
  std::array<double, 4> q{};
  mju_mat2Quat(q.data(), R);
  return q;
}

fs::path scene_file(const AlohaTaskOptions& o) {
  const std::string assets = find_gym_aloha_assets(o.assets);
  return fs::path(assets) / (o.scene == AlohaScene::kTransferCube ? "bimanual_viperx_transfer_cube.xml"
                                                                  : "bimanual_viperx_insertion.xml");
}

}  // namespace

std::string find_gym_aloha_assets(const std::string& configured) {
  std::vector<fs::path> tried;
  auto ok = [](const fs::path& p) { return fs::exists(p / "bimanual_viperx_transfer_cube.xml"); };
  if (!configured.empty()) {
    if (ok(configured)) return configured;
    throw IoError(
        fmt::format("gym-aloha assets '{}': no bimanual_viperx_transfer_cube.xml there", configured));
  }
  if (const char* env = std::getenv("FLUXVLA_GYM_ALOHA_ASSETS")) {
    if (ok(env)) return env;
    tried.emplace_back(env);
  }
  const fs::path relative = fs::path("build") / "_deps" / "gym_aloha-0.1.5" / "assets";
  std::vector<fs::path> starts = {fs::current_path()};
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) starts.push_back(exe.parent_path());
  for (const fs::path& start : starts) {
    for (fs::path p = start; !p.empty(); p = p.parent_path()) {
      if (ok(p / relative)) return (p / relative).string();
      tried.push_back(p / relative);
      if (p == p.root_path()) break;
    }
  }
  throw IoError(
      fmt::format("gym-aloha assets not found (scripts/bootstrap fetches them into build/_deps; or set "
                  "FLUXVLA_GYM_ALOHA_ASSETS "
                  "or the task's `assets`); looked in {} places, e.g. {}",
                  tried.size(), tried.empty() ? std::string("-") : tried.front().string()));
}

void AlohaTaskOptions::validate() const {
  if (instructions.empty()) throw ConfigError("instructions: at least one");
  if (horizon < 1) throw ConfigError(fmt::format("horizon = {}: must be >= 1", horizon));
}

// ---- the env ------------------------------------------------------------------------------------

namespace {

class AlohaEnv final : public Env {
 public:
  AlohaEnv(const AlohaTaskOptions& task, TaskInfo info, ModelPtr model, const EnvOptions& options)
      : Env(std::move(info), std::move(model), options), task_(task) {
    const std::string what = "task " + task_.name;
    for (int a = 0; a < 2; ++a) {
      for (int j = 0; j < 6; ++j) {
        const int id =
            require_id(model_.get(), mjOBJ_JOINT, arm_joint_names(a)[static_cast<size_t>(j)], what);
        qpos_adr_[a][j] = model_->jnt_qposadr[id];
      }
      finger_qpos_[a] = model_->jnt_qposadr[require_id(model_.get(), mjOBJ_JOINT,
                                                       fmt::format("{}/left_finger", kArms[a]), what)];
      finger_geom_[a][0] =
          require_id(model_.get(), mjOBJ_GEOM, fmt::format("{}/10_left_gripper_finger", kArms[a]), what);
      finger_geom_[a][1] =
          require_id(model_.get(), mjOBJ_GEOM, fmt::format("{}/10_right_gripper_finger", kArms[a]), what);
      pinch_[a] = require_id(model_.get(), mjOBJ_SITE, fmt::format("{}/pinch", kArms[a]), what);
    }
    table_ = require_id(model_.get(), mjOBJ_BODY, "table", what);
    for (int a = 0; a < 2; ++a) arm_base_[a] = require_id(model_.get(), mjOBJ_BODY, kArms[a], what);
    if (task_.scene == AlohaScene::kTransferCube) {
      box_ = require_id(model_.get(), mjOBJ_BODY, "box", what);
      box_joint_ = model_->jnt_qposadr[require_id(model_.get(), mjOBJ_JOINT, "red_box_joint", what)];
    } else {
      peg_ = require_id(model_.get(), mjOBJ_BODY, "peg", what);
      socket_ = require_id(model_.get(), mjOBJ_BODY, "socket", what);
      peg_joint_ = model_->jnt_qposadr[require_id(model_.get(), mjOBJ_JOINT, "red_peg_joint", what)];
      socket_joint_ = model_->jnt_qposadr[require_id(model_.get(), mjOBJ_JOINT, "blue_socket_joint", what)];
      pin_ = require_id(model_.get(), mjOBJ_GEOM, "pin", what);
      for (int i = 0; i < 4; ++i)
        sockets_[i] = require_id(model_.get(), mjOBJ_GEOM, fmt::format("socket-{}", i + 1), what);
    }
  }

  void reset(uint64_t seed) override {
    Rng rng(seed);
    mj_resetData(model_.get(), data_.get());
    for (int i = 0; i < 16; ++i) {
      data_->qpos[i] = kStartArmPose[i];
      data_->ctrl[i] = kStartArmPose[i];
    }
    auto place = [&](int adr, double x0, double x1, double y0, double y1) {
      data_->qpos[adr] = rng.uniform(x0, x1);
      data_->qpos[adr + 1] = rng.uniform(y0, y1);
      data_->qpos[adr + 2] = 0.05;
      data_->qpos[adr + 3] = 1;
      data_->qpos[adr + 4] = data_->qpos[adr + 5] = data_->qpos[adr + 6] = 0;
    };
    if (task_.scene == AlohaScene::kTransferCube) {
      place(box_joint_, 0.0, 0.2, 0.4, 0.6);
    } else {
      place(peg_joint_, 0.1, 0.2, 0.4, 0.6);
      place(socket_joint_, -0.2, -0.1, 0.4, 0.6);
    }
    mj_forward(model_.get(), data_.get());
    for (int i = 0; i < 100; ++i) mj_step(model_.get(), data_.get());  // 0.2 s: the objects land
    mj_forward(model_.get(), data_.get());
    const auto& instructions = task_.instructions;
    begin_episode(
        instructions[static_cast<size_t>(rng.uniform_int(0, static_cast<int64_t>(instructions.size()) - 1))]);
  }

  bool success() const override { return reward_level() == 4; }
  std::unique_ptr<Expert> make_expert(const ExpertOptions& options) const override;

  const AlohaTaskOptions& task() const { return task_; }
  int pinch(int arm) const { return pinch_[arm]; }
  std::array<double, 3> body_pos(int b) const {
    return {data_->xpos[3 * b], data_->xpos[3 * b + 1], data_->xpos[3 * b + 2]};
  }
  int box() const { return box_; }
  int arm_base(int arm) const { return arm_base_[arm]; }
  int peg() const { return peg_; }
  int socket() const { return socket_; }
  bool touches(int geom, int body) const { return geom_touches_body(model_.get(), data_.get(), geom, body); }
  const std::array<std::array<int, 2>, 2>& finger_geoms() const { return finger_geom_; }

  // gym-aloha's reward (0..4) of the current state.
  int reward_level() const {
    const mjModel* m = model_.get();
    const mjData* d = data_.get();
    if (task_.scene == AlohaScene::kTransferCube) {
      const bool left = touches(finger_geom_[0][0], box_) || touches(finger_geom_[0][1], box_);
      const bool right = touches(finger_geom_[1][0], box_) || touches(finger_geom_[1][1], box_);
      const bool table = bodies_touch(m, d, box_, table_);
      if (left && !table) return 4;
      if (left) return 3;
      if (right && !table) return 2;
      return right ? 1 : 0;
    }
    auto geom_pair = [&](int g1, int g2) {
      for (int i = 0; i < d->ncon; ++i) {
        const mjContact& c = d->contact[i];
        if ((c.geom[0] == g1 && c.geom[1] == g2) || (c.geom[0] == g2 && c.geom[1] == g1)) return true;
      }
      return false;
    };
    const int peg_geom = m->body_geomadr[peg_];
    if (geom_pair(peg_geom, pin_)) return 4;
    bool peg_socket = false, socket_table = false;
    for (int s : sockets_) {
      peg_socket = peg_socket || geom_pair(peg_geom, s);
      socket_table = socket_table || geom_touches_body(m, d, s, table_);
    }
    const bool peg_table = bodies_touch(m, d, peg_, table_);
    if (peg_socket && !peg_table && !socket_table) return 3;
    const bool left = touches(finger_geom_[0][0], socket_) || touches(finger_geom_[0][1], socket_);
    const bool right = touches(finger_geom_[1][0], peg_) || touches(finger_geom_[1][1], peg_);
    if (left && right && !peg_table && !socket_table) return 2;
    return left && right ? 1 : 0;
  }

 protected:
  void apply_action(const double* a) override {
    for (int arm = 0; arm < 2; ++arm) {
      const double* q = a + 7 * arm;
      for (int j = 0; j < 6; ++j) data_->ctrl[8 * arm + j] = q[j];
      const double finger = unnormalize_finger(q[6]);
      data_->ctrl[8 * arm + 6] = finger;
      data_->ctrl[8 * arm + 7] = -finger;
    }
  }
  void write_state(float* s) const override {
    for (int arm = 0; arm < 2; ++arm) {
      for (int j = 0; j < 6; ++j) s[7 * arm + j] = static_cast<float>(data_->qpos[qpos_adr_[arm][j]]);
      s[7 * arm + 6] = static_cast<float>(normalize_finger(data_->qpos[finger_qpos_[arm]]));
    }
  }
  void write_joint_state(float* j) const override {
    for (int i = 0; i < 16; ++i) j[i] = static_cast<float>(data_->qpos[i]);
  }
  double staged_reward() const override { return reward_level() / 4.0; }

 private:
  AlohaTaskOptions task_;
  int qpos_adr_[2][6] = {};
  int finger_qpos_[2] = {};
  std::array<std::array<int, 2>, 2> finger_geom_{};
  int pinch_[2] = {};
  int arm_base_[2] = {-1, -1};
  int table_ = -1, box_ = -1, peg_ = -1, socket_ = -1, box_joint_ = -1, peg_joint_ = -1, socket_joint_ = -1,
      pin_ = -1;
  int sockets_[4] = {};
};

// ---- the expert ---------------------------------------------------------------------------------

// One arm: a pinch-site setpoint that moves toward the phase's target at bounded speed and is
// tracked through IK, plus the gripper command.
struct ArmTrack {
  std::unique_ptr<PoseIk> ik;
  EefPose setpoint, target;
  double gripper = 1.0;  // normalized: 1 open, 0 closed

  void step_setpoint(double max_move, double max_turn) {
    double d[3], n = 0;
    for (int i = 0; i < 3; ++i) {
      d[i] = target.pos[i] - setpoint.pos[i];
      n += d[i] * d[i];
    }
    n = std::sqrt(n);
    const double k = n > max_move ? max_move / n : 1.0;
    for (int i = 0; i < 3; ++i) setpoint.pos[i] += k * d[i];
    double rv[3];
    mju_subQuat(rv, target.quat.data(), setpoint.quat.data());
    const double angle = std::sqrt(rv[0] * rv[0] + rv[1] * rv[1] + rv[2] * rv[2]);
    if (angle > 1e-9) {
      const double a = std::min(angle, max_turn);
      const std::array<double, 3> axis = {rv[0] / angle, rv[1] / angle, rv[2] / angle};
      setpoint.quat = quat_multiply(setpoint.quat, quat_from_axis_angle(axis, a));
    }
  }
  bool settled(const mjData* data, int site, double tolerance) const {
    const EefPose p = site_pose(data, site);
    double e = 0, s = 0;
    for (int i = 0; i < 3; ++i) {
      e += (p.pos[i] - target.pos[i]) * (p.pos[i] - target.pos[i]);
      s += (setpoint.pos[i] - target.pos[i]) * (setpoint.pos[i] - target.pos[i]);
    }
    return std::sqrt(e) < tolerance && std::sqrt(s) < 1e-6;
  }
};

// Pinch-site waypoint scripts for both scenes, tracked by one PoseIk per arm. Grasps are planned
// in each arm's own vertical plane through the object (gripper axis 60 degrees below horizontal,
// fingers closing horizontally), so forearm roll and wrist rotate stay near zero: the ViperX wrist
// servos are weak (kp 10-50 against frictionloss 30) and lag when asked to turn.
class AlohaExpert final : public Expert {
 public:
  explicit AlohaExpert(const AlohaEnv& env) : insertion_(env.task().scene == AlohaScene::kInsertion) {
    for (int a = 0; a < 2; ++a) {
      std::vector<double> home(kStartArmPose + 8 * a, kStartArmPose + 8 * a + 6);
      arms_[a].ik = std::make_unique<PoseIk>(env.model(), arm_joint_names(a),
                                             fmt::format("{}/pinch", kArms[a]), home, "aloha expert");
      arms_[a].setpoint = site_pose(env.data(), env.pinch(a));
      arms_[a].target = arms_[a].setpoint;
    }
  }

  std::string phase() const override {
    return fmt::format("{} phase {}", insertion_ ? "insertion" : "transfer", phase_);
  }

  bool act(Env& base, double* action) override {
    auto& env = static_cast<AlohaEnv&>(base);
    if (!started_) {
      started_ = true;
      enter(env, 0);
    }
    ++phase_steps_;
    if (insertion_)
      advance_insertion(env);
    else
      advance_transfer(env);
    if (phase_steps_ > (phase_ == 5 ? 250 : 150)) return false;  // 3 s (insertion: 5 s) without progress
    for (int a = 0; a < 2; ++a) {
      ArmTrack& arm = arms_[a];
      arm.step_setpoint(slow_ ? 0.0025 : 0.008, 0.05);
      const std::vector<double>& q = arm.ik->solve(env.data(), arm.setpoint, 6, 0.5);
      for (int j = 0; j < 6; ++j) action[7 * a + j] = q[static_cast<size_t>(j)];
      action[7 * a + 6] = arm.gripper;
    }
    return true;
  }

 private:
  // The in-plane grasp orientation of `arm` for an object at `object` (see the class comment);
  // of the two finger directions, the one closer to the gripper's current one.
  std::array<double, 4> plane_grasp(const AlohaEnv& env, int arm, const std::array<double, 3>& object,
                                    std::array<double, 3>* axis) const {
    const auto base = env.body_pos(env.arm_base(arm));
    double ux = object[0] - base[0], uy = object[1] - base[1];
    const double un = std::hypot(ux, uy);
    ux /= un;
    uy /= un;
    *axis = {0.5 * ux, 0.5 * uy, -0.8660254};
    std::array<double, 3> fingers = {-uy, ux, 0};
    double now[9];
    mju_quat2Mat(now, site_pose(env.data(), env.pinch(arm)).quat.data());
    if (now[1] * fingers[0] + now[4] * fingers[1] + now[7] * fingers[2] < 0) fingers = {uy, -ux, 0};
    return quat_from_axes(*axis, fingers);
  }

  // Above the object along the gripper axis (the approach), then its upper half (the grasp).
  void approach(const AlohaEnv& env, int arm, int body) {
    const auto o = env.body_pos(body);
    std::array<double, 3> axis{};
    arms_[arm].target.quat = plane_grasp(env, arm, o, &axis);
    arms_[arm].target.pos = {o[0] - 0.07 * axis[0], o[1] - 0.07 * axis[1], o[2] - 0.07 * axis[2]};
    arms_[arm].gripper = 1;
  }
  void descend(const AlohaEnv& env, int arm, int body) {
    const auto o = env.body_pos(body);
    arms_[arm].target.pos = {o[0], o[1], o[2] + 0.012};  // fingertips clear the table
  }

  void enter(const AlohaEnv& env, int phase) {
    phase_ = phase;
    phase_steps_ = 0;
    slow_ = false;
    if (insertion_)
      enter_insertion(env);
    else
      enter_transfer(env);
  }

  // transfer_cube: 0 right above the cube, 1 right down, 2 right closes, 3 both to the meeting
  // point, 4 left in, 5 left closes, 6 right opens, 7 right away, 8 hold.
  void enter_transfer(const AlohaEnv& env) {
    ArmTrack& L = arms_[0];
    ArmTrack& R = arms_[1];
    // The left gripper comes horizontally from -x, fingers closing along world z: the faces the
    // right fingers leave free.
    const std::array<double, 4> left_quat = quat_from_axes({1, 0, 0}, {0, 0, 1});
    const std::array<double, 3> meet = {0.0, 0.5, 0.25};
    const auto box = env.body_pos(env.box());
    switch (phase_) {
      case 0: approach(env, 1, env.box()); break;
      case 1:
        descend(env, 1, env.box());
        slow_ = true;
        break;
      case 2: R.gripper = 0; break;
      case 3:
        R.target.pos = meet;
        L.target.pos = {meet[0] - 0.12, meet[1], meet[2]};
        L.target.quat = left_quat;
        L.gripper = 1;
        break;
      case 4:
        L.target.pos = {box[0] - 0.012, box[1], box[2]};
        slow_ = true;
        break;
      case 5: L.gripper = 0; break;
      case 6: R.gripper = 1; break;
      case 7: R.target.pos = {R.target.pos[0] + 0.08, R.target.pos[1], R.target.pos[2] + 0.05}; break;
      default: break;
    }
  }

  void advance_transfer(const AlohaEnv& env) {
    const mjData* d = env.data();
    const ArmTrack& L = arms_[0];
    const ArmTrack& R = arms_[1];
    switch (phase_) {
      case 0:
      case 1:
        if (R.settled(d, env.pinch(1), 0.012)) enter(env, phase_ + 1);
        break;
      case 2:
      case 5:
        if (phase_steps_ >= 25) enter(env, phase_ + 1);
        break;
      case 3:
        if (R.settled(d, env.pinch(1), 0.015) && L.settled(d, env.pinch(0), 0.015)) enter(env, 4);
        break;
      case 4:
        if (L.settled(d, env.pinch(0), 0.012)) enter(env, 5);
        break;
      case 6:
        if (phase_steps_ >= 15) enter(env, 7);
        break;
      case 7:
        if (R.settled(d, env.pinch(1), 0.02) || phase_steps_ > 40) enter(env, 8);
        break;
      default: phase_steps_ = 0; break;
    }
  }

  // insertion: 0 both above their object (right: peg, left: socket), 1 both down, 2 both close,
  // 3 both lift, 4 the socket to its insertion pose and the peg in line 15 cm to its +x side,
  // 5 the peg slides in until it touches the pin (closed loop on the object poses), 6 hold.
  void enter_insertion(const AlohaEnv& env) {
    ArmTrack& L = arms_[0];
    ArmTrack& R = arms_[1];
    switch (phase_) {
      case 0:
        approach(env, 1, env.peg());
        approach(env, 0, env.socket());
        break;
      case 1:
        descend(env, 1, env.peg());
        descend(env, 0, env.socket());
        slow_ = true;
        break;
      case 2:
        R.gripper = 0;
        L.gripper = 0;
        break;
      case 3:
        R.target.pos[2] += 0.15;
        L.target.pos[2] += 0.15;
        break;
      case 4: {
        // Move each gripper by where its object must go minus where it is, and turn both about
        // world z so that the objects' axes line up with x (the in-plane grasps turned them by
        // the angle of each arm's plane).
        const auto socket = env.body_pos(env.socket());
        const std::array<double, 3> socket_goal = {-0.07, 0.5, 0.2};
        for (int i = 0; i < 3; ++i)
          L.target.pos[i] = site_pose(env.data(), env.pinch(0)).pos[i] + socket_goal[i] - socket[i];
        L.target.quat =
            quat_multiply(quat_from_axis_angle({0, 0, 1}, -yaw_of(env, env.socket())), L.target.quat);
        R.target.quat =
            quat_multiply(quat_from_axis_angle({0, 0, 1}, -yaw_of(env, env.peg())), R.target.quat);
        break;
      }
      default: break;
    }
    if (phase_ >= 4) slow_ = phase_ == 5;
    if (phase_ == 5) insert_offset_ = 0.15;
  }

  static double yaw_of(const AlohaEnv& env, int body) {
    const double* R = env.data()->xmat + 9 * body;
    double yaw = std::atan2(R[3], R[0]);
    if (yaw > M_PI / 2) yaw -= M_PI;  // the objects are symmetric under a half turn
    if (yaw < -M_PI / 2) yaw += M_PI;
    return yaw;
  }

  // The socket's axis (its body x axis, world frame), pointing to the side the peg comes from.
  std::array<double, 3> socket_axis(const AlohaEnv& env) const {
    const double* R = env.data()->xmat + 9 * env.socket();
    std::array<double, 3> a = {R[0], R[3], R[6]};
    if (a[0] < 0) a = {-a[0], -a[1], -a[2]};
    return a;
  }

  // Error of the peg's centre from the point `offset` along the socket's axis from its centre
  // (the grasps turn both objects a little, so the line is the socket's, not world x).
  std::array<double, 3> peg_error(const AlohaEnv& env, double offset) const {
    const auto peg = env.body_pos(env.peg());
    const auto socket = env.body_pos(env.socket());
    const auto axis = socket_axis(env);
    return {socket[0] + offset * axis[0] - peg[0], socket[1] + offset * axis[1] - peg[1],
            socket[2] + offset * axis[2] - peg[2]};
  }

  // Proportional-integral action on the peg's pose error (the servos of the arm holding the peg
  // sag under load: a purely proportional target stops short).
  void track_peg(const AlohaEnv& env, double offset) {
    const auto e = peg_error(env, offset);
    const auto pinch = site_pose(env.data(), env.pinch(1)).pos;
    for (int i = 0; i < 3; ++i) {
      peg_integral_[i] = std::clamp(peg_integral_[i] + 0.03 * e[i], -0.02, 0.02);
      arms_[1].target.pos[i] = pinch[i] + e[i] + peg_integral_[i];
    }
  }
  std::array<double, 3> peg_integral_{};

  void advance_insertion(const AlohaEnv& env) {
    const mjData* d = env.data();
    const ArmTrack& L = arms_[0];
    const ArmTrack& R = arms_[1];
    switch (phase_) {
      case 0:
      case 1:
      case 3:
        if (R.settled(d, env.pinch(1), 0.012) && L.settled(d, env.pinch(0), 0.012)) enter(env, phase_ + 1);
        break;
      case 2:
        if (phase_steps_ >= 25) enter(env, 3);
        break;
      case 4: {
        track_peg(env, 0.15);
        const auto e = peg_error(env, 0.15);
        const double misalignment = std::fabs(yaw_of(env, env.peg()) - yaw_of(env, env.socket()));
        if (L.settled(d, env.pinch(0), 0.015) && std::sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) < 0.003 &&
            misalignment < 0.08)
          enter(env, 5);
        break;
      }
      case 5: {
        // The goal slides in along the axis 1.5 mm a step (the peg follows closely, so the
        // across-axis corrections are not swamped by the along-axis motion).
        insert_offset_ = std::max(0.085, insert_offset_ - 0.0015);
        track_peg(env, insert_offset_);
        // Off the axis by more than the clearance allows (8 mm): back out and line up again.
        const auto axis = socket_axis(env);
        const auto e = peg_error(env, insert_offset_);
        const double along = e[0] * axis[0] + e[1] * axis[1] + e[2] * axis[2];
        double off = 0;
        for (int i = 0; i < 3; ++i) off += (e[i] - along * axis[i]) * (e[i] - along * axis[i]);
        if (env.success()) {
          enter(env, 6);
        } else if (std::sqrt(off) > 0.005 && ++backoffs_ <= 3) {
          enter(env, 4);
        }
        break;
      }
      default: phase_steps_ = 0; break;
    }
  }

  ArmTrack arms_[2];
  const bool insertion_;
  bool started_ = false, slow_ = false;
  int phase_ = 0, phase_steps_ = 0, backoffs_ = 0;
  double insert_offset_ = 0.15;
};

std::unique_ptr<Expert> AlohaEnv::make_expert(const ExpertOptions&) const {
  return std::make_unique<AlohaExpert>(*this);
}

}  // namespace

// ---- the task -----------------------------------------------------------------------------------

namespace {

SpecPtr aloha_spec(const AlohaTaskOptions& o) {
  const fs::path file = scene_file(o);
  SpecPtr spec = parse_mjcf(file);
  // Absolute mesh folder: the exported MJCF (`fluxvla sim export`) then loads from anywhere.
  mjs_setString(spec->compiler.meshdir, fs::absolute(file.parent_path()).string().c_str());
  for (const char* arm : kArms) {
    mjsBody* gripper = mjs_findBody(spec.get(), fmt::format("{}/gripper_link", arm).c_str());
    if (gripper == nullptr) throw FormatError(fmt::format("gym-aloha scene: no body {}/gripper_link", arm));
    mjsSite* site = mjs_addSite(gripper, nullptr);
    set_name(site->element, fmt::format("{}/pinch", arm));
    site->pos[0] = kPinchOffset;
    site->size[0] = 0.005;
    site->rgba[3] = 0;
  }
  return spec;
}

}  // namespace

AlohaTask::AlohaTask(Options options) : options_(std::move(options)) {
  SpecPtr spec = aloha_spec(options_);
  model_ = compile_spec(spec.get(), "task " + options_.name);
  if (std::fabs(model_->opt.timestep * 10 - kControlPeriod) > 1e-12)
    throw FormatError(
        fmt::format("gym-aloha scene: physics step {} s, expected 0.002", model_->opt.timestep));
  mjcf_ = spec_to_mjcf(spec.get(), "task " + options_.name);
  info_.name = options_.name;
  info_.suite = options_.suite;
  info_.description = options_.description;
  info_.robot_type = "aloha_viperx_bimanual";
  info_.action_space = ActionSpace::kJointPosition;
  info_.action_dim = 14;
  info_.state_dim = 14;
  info_.joint_dim = 16;
  info_.horizon = static_cast<int>(options_.horizon);
  info_.control_hz = 1.0 / kControlPeriod;
  info_.cameras = options_.cameras;
  info_.objects = options_.scene == AlohaScene::kTransferCube ? std::vector<std::string>{"box"}
                                                              : std::vector<std::string>{"peg", "socket"};
  info_.instructions = options_.instructions;
  for (const char* side : {"left", "right"}) {
    for (const char* j : kArmJoints) info_.action_names.push_back(fmt::format("{}_arm_{}", side, j));
    info_.action_names.push_back(fmt::format("{}_arm_gripper", side));
  }
  info_.state_names = info_.action_names;
  for (const std::string& c : options_.cameras)
    require_id(model_.get(), mjOBJ_CAMERA, c, "task " + options_.name);
}

std::string AlohaTask::scene_mjcf_at(uint64_t seed) const {
  auto env = make_env({.cameras = std::vector<std::string>{}});
  env->reset(seed);
  SpecPtr spec = aloha_spec(options_);
  // The published scene ships its own keyframe; ours is added beside it.
  mjsKey* key = mjs_addKey(spec.get());
  set_name(key->element, "initial");
  mjs_setDouble(key->qpos, env->data()->qpos, env->model()->nq);
  mjs_setDouble(key->ctrl, env->data()->ctrl, env->model()->nu);
  compile_spec(spec.get(), "task " + options_.name);  // MuJoCo writes MJCF only of a compiled spec
  return spec_to_mjcf(spec.get(), "task " + options_.name);
}

std::unique_ptr<Env> AlohaTask::make_env(const EnvOptions& options) const {
  ModelPtr copy(mj_copyModel(nullptr, model_.get()));
  if (!copy) throw Error("MuJoCo: mj_copyModel failed");
  return std::make_unique<AlohaEnv>(options_, info_, std::move(copy), options);
}

}  // namespace fluxvla::sim
