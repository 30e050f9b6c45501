#include "fluxvla/sim/tabletop_task.h"

#include <algorithm>
#include <cmath>
#include <set>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/text.h"
#include "fluxvla/sim/panda_arm.h"
#include "fluxvla/sim/tabletop_env.h"

namespace fluxvla::sim {

namespace {

constexpr double kSettleSeconds = 0.3;

std::array<float, 4> to_rgba(const std::array<double, 4>& c) {
  return {static_cast<float>(c[0]), static_cast<float>(c[1]), static_cast<float>(c[2]),
          static_cast<float>(c[3])};
}

ObjectSpec object_spec(const TaskObjectSpec& o) {
  return {o.name, o.shape, o.size, to_rgba(o.rgba), o.mass, o.friction};
}

// Radius of the circle that holds a part's footprint on the table.
double footprint_radius(const TaskObjectSpec& o) {
  switch (o.shape) {
    case ObjectShape::kBox: return std::hypot(o.size[0], o.size[1]);
    case ObjectShape::kCylinder: return o.size[0];
    case ObjectShape::kSphere: return o.size[0];
  }
  return o.size[0];
}
double footprint_radius(const TaskFixtureSpec& f) {
  switch (f.kind) {
    case FixtureKind::kPlate: return f.size[0];
    case FixtureKind::kBin: return std::hypot(f.size[0] + 0.008, f.size[1] + 0.008);
    case FixtureKind::kDrawer: return std::hypot(f.size[0] + 0.08, f.size[1]);
    case FixtureKind::kLidBox: return std::hypot(f.size[0], f.size[1]);
  }
  return f.size[0];
}

void check_range(const std::array<double, 2>& r, const char* key) {
  if (!(r[0] <= r[1])) throw ConfigError(fmt::format("{}: [{}, {}] must be [min, max]", key, r[0], r[1]));
}

const double kJointHome[7] = {0.0, -0.35, 0.0, -2.45, 0.0, 2.1, 0.785};

}  // namespace

// ---- options ----------------------------------------------------------------------------------

void RegionSpec::validate() const {
  check_range(x, "x");
  check_range(y, "y");
}

void TaskObjectSpec::validate() const {
  for (double s : {size[0], shape == ObjectShape::kSphere ? size[0] : size[1]})
    if (!(s > 0)) throw ConfigError(fmt::format("size: {}, {}, {} must be > 0", size[0], size[1], size[2]));
  if (shape == ObjectShape::kBox && !(size[2] > 0))
    throw ConfigError("size: a box needs three half sizes > 0");
  if (!(mass > 0)) throw ConfigError(fmt::format("mass = {}: must be > 0", mass));
  if (!(friction > 0)) throw ConfigError(fmt::format("friction = {}: must be > 0", friction));
  if (region.empty() && on.empty()) throw ConfigError("region: required (or `on` an object placed earlier)");
  check_range(yaw, "yaw");
}

void TaskFixtureSpec::validate() const {
  if (region.empty()) throw ConfigError("region: required");
  check_range(yaw, "yaw");
  if (!(size[0] > 0) || !(size[1] > 0)) throw ConfigError("size: the first two values must be > 0");
  if ((kind == FixtureKind::kBin || kind == FixtureKind::kDrawer || kind == FixtureKind::kLidBox) &&
      !(size[2] > 0))
    throw ConfigError("size: a bin, drawer or lid_box needs three sizes > 0");
  if (motion.amplitude < 0 || !(motion.period_s > 0))
    throw ConfigError("motion: amplitude must be >= 0 and period_s > 0");
}

void ExpertStepSpec::validate() const {
  if (object.empty()) throw ConfigError("object: required");
  if (kind == ExpertStepKind::kPickPlace && target.empty())
    throw ConfigError("target: pick_place needs a target");
}

void TabletopTaskOptions::validate() const {
  if (instructions.empty()) throw ConfigError("instructions: at least one");
  if (horizon < 1) throw ConfigError(fmt::format("horizon = {}: must be >= 1", horizon));
  if (!(control_hz > 0)) throw ConfigError(fmt::format("control_hz = {}: must be > 0", control_hz));
  if (goal.empty()) throw ConfigError("goal: at least one predicate");
  if (expert.empty()) throw ConfigError("expert: at least one step");
  std::set<std::string> names;
  std::vector<std::string> region_names;
  for (const auto& [r, _] : regions) region_names.push_back(r);
  auto check_region = [&](const std::string& key, const std::string& region) {
    if (!region.empty() && regions.count(region) == 0)
      throw ConfigError(fmt::format("{}.region: unknown region '{}'{} (regions: {})", key, region,
                                    did_you_mean(region, region_names), join(region_names)));
  };
  for (size_t i = 0; i < fixtures.size(); ++i) {
    if (!names.insert(fixtures[i].name).second)
      throw ConfigError(fmt::format("fixtures[{}].name: '{}' is used twice", i, fixtures[i].name));
    check_region(fmt::format("fixtures[{}]", i), fixtures[i].region);
  }
  std::set<std::string> placed;
  for (size_t i = 0; i < objects.size(); ++i) {
    if (!names.insert(objects[i].name).second)
      throw ConfigError(fmt::format("objects[{}].name: '{}' is used twice", i, objects[i].name));
    check_region(fmt::format("objects[{}]", i), objects[i].region);
    if (!objects[i].on.empty() && placed.count(objects[i].on) == 0)
      throw ConfigError(
          fmt::format("objects[{}].on: '{}' is not an object declared before it", i, objects[i].on));
    placed.insert(objects[i].name);
  }
  std::vector<std::string> all(names.begin(), names.end());
  for (size_t i = 0; i < expert.size(); ++i) {
    for (const std::string& n : {expert[i].object, expert[i].target}) {
      if (!n.empty() && names.count(n) == 0)
        throw ConfigError(fmt::format("expert[{}]: unknown part '{}'{} (parts: {})", i, n,
                                      did_you_mean(n, all), join(all)));
    }
  }
}

// ---- the task -----------------------------------------------------------------------------------

SceneBuilder TabletopTask::compose(const std::map<std::string, std::array<double, 4>>* fixture_poses) const {
  const Options& o = options_;
  SceneBuilder scene(o.name);
  scene.add_table({});
  add_panda_arm(&scene, {});
  for (const TaskFixtureSpec& f : o.fixtures) {
    std::array<double, 3> pos = {0, 0, 0};
    double yaw = 0;
    if (fixture_poses != nullptr) {
      const auto& p = fixture_poses->at(f.name);
      pos = {p[0], p[1], p[2]};
      yaw = p[3];
    }
    mjsBody* b = scene.add_fixture({f.name, f.kind, pos, yaw, f.size, to_rgba(f.rgba)});
    if (f.motion.amplitude > 0) {
      mjsJoint* j = mjs_addJoint(b, nullptr);
      set_name(j->element, f.name + "/motion");
      j->type = mjJNT_SLIDE;
      const double n = std::sqrt(f.motion.axis[0] * f.motion.axis[0] + f.motion.axis[1] * f.motion.axis[1] +
                                 f.motion.axis[2] * f.motion.axis[2]);
      if (!(n > 0)) throw ConfigError(fmt::format("fixture '{}': motion.axis must be non-zero", f.name));
      for (int i = 0; i < 3; ++i) j->axis[i] = f.motion.axis[i] / n;
      j->damping[0] = 5.0;
      mjsActuator* a = mjs_addActuator(scene.spec(), nullptr);
      set_name(a->element, f.name + "/drive");
      a->trntype = mjTRN_JOINT;
      mjs_setString(a->target, (f.name + "/motion").c_str());
      double kv[1] = {200};
      mjs_setToPosition(a, 5000, kv, nullptr, nullptr, 0);
    }
  }
  for (const TaskObjectSpec& obj : o.objects) scene.add_object(object_spec(obj));
  CameraSpec agentview = o.agentview;
  agentview.name = "agentview";
  scene.add_camera(agentview);
  scene.add_lights();
  return scene;
}

TabletopTask::TabletopTask(Options options) : options_(std::move(options)) {
  const Options& o = options_;
  SceneBuilder scene = compose(nullptr);
  model_ = scene.compile();
  mjcf_ = scene.to_mjcf();

  info_.name = o.name;
  info_.suite = o.suite;
  info_.description = o.description;
  info_.robot_type = "fluxvla_panda_primitive";
  info_.action_space = o.action_space;
  info_.action_dim = action_dim(o.action_space);
  info_.state_dim = 8;
  info_.joint_dim = 9;
  info_.horizon = static_cast<int>(o.horizon);
  info_.control_hz = o.control_hz;
  info_.cameras = o.cameras;
  for (const auto& obj : o.objects) info_.objects.push_back(obj.name);
  for (const auto& f : o.fixtures) info_.fixtures.push_back(f.name);
  info_.instructions = o.instructions;
  info_.action_names = o.action_space == ActionSpace::kDeltaEef
                           ? std::vector<std::string>{"dx", "dy", "dz", "drx", "dry", "drz", "gripper"}
                           : std::vector<std::string>{"q1", "q2", "q3", "q4", "q5", "q6", "q7", "gripper"};
  info_.state_names = {"grip_x",  "grip_y",  "grip_z",      "grip_rx",
                       "grip_ry", "grip_rz", "finger_left", "finger_right"};
  // Build one env now so that a config whose goals or cameras name missing parts fails here.
  (void)make_env({.cameras = std::vector<std::string>{}});
  for (const std::string& c : o.cameras)
    require_id(model_.get(), mjOBJ_CAMERA, c, fmt::format("task '{}' cameras", o.name));
}

std::unique_ptr<Env> TabletopTask::make_env(const EnvOptions& options) const {
  ModelPtr copy(mj_copyModel(nullptr, model_.get()));
  if (!copy) throw Error("MuJoCo: mj_copyModel failed");
  return std::make_unique<TabletopEnv>(options_, info_, std::move(copy), options);
}

std::string TabletopTask::scene_mjcf() const { return mjcf_; }

std::string TabletopTask::scene_mjcf_at(uint64_t seed) const {
  auto env = make_env({.cameras = std::vector<std::string>{}});
  env->reset(seed);
  const mjModel* m = env->model();
  std::map<std::string, std::array<double, 4>> fixtures;
  for (const TaskFixtureSpec& f : options_.fixtures) {
    const int b = require_id(m, mjOBJ_BODY, f.name, "task " + options_.name);
    const double* q = m->body_quat + 4 * b;  // a yaw about z (place_parts)
    fixtures[f.name] = {m->body_pos[3 * b], m->body_pos[3 * b + 1], m->body_pos[3 * b + 2],
                        2 * std::atan2(q[3], q[0])};
  }
  SceneBuilder scene = compose(&fixtures);
  mjsKey* key = mjs_addKey(scene.spec());
  set_name(key->element, "initial");
  mjs_setDouble(key->qpos, env->data()->qpos, m->nq);
  mjs_setDouble(key->ctrl, env->data()->ctrl, m->nu);
  scene.compile();  // MuJoCo writes MJCF only of a compiled spec (and checks the keyframe's sizes)
  return scene.to_mjcf();
}

// ---- the env ------------------------------------------------------------------------------------

std::array<double, 4> grip_down_quat(double yaw) {
  // Hand z = world -z, hand y = world y: a half turn about y, then the yaw about world z.
  const auto down = quat_from_axis_angle({0, 1, 0}, M_PI);
  return quat_multiply(quat_from_axis_angle({0, 0, 1}, yaw), down);
}

TabletopEnv::TabletopEnv(const TabletopTaskOptions& task, TaskInfo info, ModelPtr model,
                         const EnvOptions& options)
    : Env(std::move(info), std::move(model), options),
      task_(task),
      controller_(model_.get(), "robot/",
                  {kJointHome[0], kJointHome[1], kJointHome[2], kJointHome[3], kJointHome[4], kJointHome[5],
                   kJointHome[6]}) {
  std::vector<std::pair<std::string, ContainerShape>> containers;
  for (const auto& f : task_.fixtures) {
    if (f.kind == FixtureKind::kBin)
      containers.emplace_back(f.name, ContainerShape{{f.size[0], f.size[1], f.size[2]}});
  }
  const ArmContacts arm{controller_.pad_geoms()};
  for (const PredicateSpec& p : task_.goal) goal_.emplace_back(p, model_.get(), arm, containers);
  for (const auto& f : task_.fixtures) {
    if (f.motion.amplitude > 0) {
      Drive d;
      d.actuator = require_id(model_.get(), mjOBJ_ACTUATOR, f.name + "/drive", "task " + task_.name);
      d.amplitude = f.motion.amplitude;
      d.period_s = f.motion.period_s;
      drives_.push_back(d);
    }
  }
  base_geom_rgba_.assign(model_->geom_rgba, model_->geom_rgba + 4 * model_->ngeom);
  base_light_diffuse_.assign(model_->light_diffuse, model_->light_diffuse + 3 * model_->nlight);
  base_cam_pos_.assign(model_->cam_pos, model_->cam_pos + 3 * model_->ncam);
  base_body_mass_.assign(model_->body_mass, model_->body_mass + model_->nbody);
  base_body_inertia_.assign(model_->body_inertia, model_->body_inertia + 3 * model_->nbody);
  base_geom_friction_.assign(model_->geom_friction, model_->geom_friction + 3 * model_->ngeom);
  for (const auto& s : task_.expert) {
    body(s.object);
    if (!s.target.empty()) body(s.target);
    if (s.kind == ExpertStepKind::kOpenDrawer) {
      drawer_handle_site(s.object);
      drawer_slide_joint(s.object);
    }
  }
}

int TabletopEnv::body(const std::string& name) const {
  return require_id(model_.get(), mjOBJ_BODY, name, "task " + task_.name);
}

std::array<double, 3> TabletopEnv::body_pos(int b) const {
  return {data_->xpos[3 * b], data_->xpos[3 * b + 1], data_->xpos[3 * b + 2]};
}

double TabletopEnv::body_yaw(int b) const {
  const double* R = data_->xmat + 9 * b;
  return std::atan2(R[3], R[0]);  // the body x axis's direction in the horizontal plane
}

const TaskFixtureSpec* TabletopEnv::fixture(const std::string& name) const {
  for (const auto& f : task_.fixtures)
    if (f.name == name) return &f;
  return nullptr;
}
const TaskObjectSpec* TabletopEnv::object(const std::string& name) const {
  for (const auto& o : task_.objects)
    if (o.name == name) return &o;
  return nullptr;
}
bool TabletopEnv::is_fixture(const std::string& name) const { return fixture(name) != nullptr; }

double TabletopEnv::half_height(const std::string& name) const {
  const TaskObjectSpec* o = object(name);
  if (o == nullptr) throw InvalidArgument(fmt::format("task {}: '{}' is not an object", task_.name, name));
  return resting_half_height(object_spec(*o));
}

double TabletopEnv::top_height(const std::string& name) const {
  if (const TaskObjectSpec* o = object(name)) return resting_half_height(object_spec(*o));
  const TaskFixtureSpec* f = fixture(name);
  if (f == nullptr) throw InvalidArgument(fmt::format("task {}: no part '{}'", task_.name, name));
  switch (f->kind) {
    case FixtureKind::kPlate: return f->size[1];
    case FixtureKind::kBin: return 0.008;  // the floor; objects are dropped from above the walls
    case FixtureKind::kDrawer: return 2 * f->size[2];
    case FixtureKind::kLidBox: return 2 * f->size[2];
  }
  return 0;
}

int TabletopEnv::drawer_handle_site(const std::string& drawer) const {
  return require_id(model_.get(), mjOBJ_SITE, drawer + "/handle_site", "task " + task_.name);
}
int TabletopEnv::drawer_slide_joint(const std::string& drawer) const {
  return require_id(model_.get(), mjOBJ_JOINT, drawer + "/slide", "task " + task_.name);
}

void TabletopEnv::randomize_appearance(Rng* rng) {
  std::copy(base_geom_rgba_.begin(), base_geom_rgba_.end(), model_->geom_rgba);
  std::copy(base_light_diffuse_.begin(), base_light_diffuse_.end(), model_->light_diffuse);
  std::copy(base_cam_pos_.begin(), base_cam_pos_.end(), model_->cam_pos);
  std::copy(base_body_mass_.begin(), base_body_mass_.end(), model_->body_mass);
  std::copy(base_body_inertia_.begin(), base_body_inertia_.end(), model_->body_inertia);
  std::copy(base_geom_friction_.begin(), base_geom_friction_.end(), model_->geom_friction);
  // Always draw the same number of values so that switching a randomization on does not change
  // the placements of the same seed.
  for (const auto& o : task_.objects) {
    const double u = rng->uniform(), mass = rng->uniform(-1, 1), friction = rng->uniform(-1, 1);
    const int g = require_id(model_.get(), mjOBJ_GEOM, o.name, "task " + task_.name);
    const int b = model_->geom_bodyid[g];
    if (options_.randomize_colors && !o.palette.empty()) {
      const auto& c = o.palette[std::min(o.palette.size() - 1, static_cast<size_t>(u * o.palette.size()))];
      for (int i = 0; i < 4; ++i) model_->geom_rgba[4 * g + i] = static_cast<float>(c[i]);
    }
    // Mass and inertia scale together (same shape, other density).
    const double k = 1.0 + options_.mass_jitter * mass;
    model_->body_mass[b] = base_body_mass_[static_cast<size_t>(b)] * k;
    for (int i = 0; i < 3; ++i)
      model_->body_inertia[3 * b + i] = base_body_inertia_[static_cast<size_t>(3 * b + i)] * k;
    model_->geom_friction[3 * g] =
        base_geom_friction_[static_cast<size_t>(3 * g)] * (1.0 + options_.friction_jitter * friction);
  }
  const double light = 1.0 + options_.light_jitter * rng->uniform(-1, 1);
  for (int i = 0; i < 3 * model_->nlight; ++i)
    model_->light_diffuse[i] = static_cast<float>(base_light_diffuse_[i] * light);
  for (int i = 0; i < 3 * model_->ncam; ++i)
    model_->cam_pos[i] = base_cam_pos_[i] + options_.camera_jitter * rng->uniform(-1, 1);
}

void TabletopEnv::place_parts(Rng* rng) {
  struct Placed {
    double x, y, r;
  };
  std::vector<Placed> placed;
  // The arm's start column is kept clear.
  placed.push_back({task_.start_grip[0], task_.start_grip[1], 0.02});
  auto draw = [&](const std::string& name, const std::string& region, double radius,
                  const std::array<double, 2>& yaw, double* x, double* y, double* angle) {
    const RegionSpec& r = task_.regions.at(region);
    for (int attempt = 0; attempt < 100; ++attempt) {
      *x = rng->uniform(r.x[0], r.x[1]);
      *y = rng->uniform(r.y[0], r.y[1]);
      *angle = rng->uniform(yaw[0], yaw[1]);
      bool free = true;
      for (const Placed& p : placed)
        free = free && std::hypot(*x - p.x, *y - p.y) >= radius + p.r + task_.min_separation;
      if (free) {
        placed.push_back({*x, *y, radius});
        return;
      }
    }
    throw Error(
        fmt::format("task {}: cannot place '{}' in region '{}' clear of the other parts (100 tries); enlarge "
                    "the region or lower min_separation",
                    task_.name, name, region));
  };
  for (const TaskFixtureSpec& f : task_.fixtures) {
    double x = 0, y = 0, yaw = 0;
    draw(f.name, f.region, footprint_radius(f), f.yaw, &x, &y, &yaw);
    const int b = body(f.name);
    model_->body_pos[3 * b] = x;
    model_->body_pos[3 * b + 1] = y;
    model_->body_pos[3 * b + 2] = 0;
    const auto q = quat_from_axis_angle({0, 0, 1}, yaw);
    for (int i = 0; i < 4; ++i) model_->body_quat[4 * b + i] = q[i];
  }
  mj_kinematics(model_.get(), data_.get());
  for (const TaskObjectSpec& o : task_.objects) {
    double x = 0, y = 0, yaw = 0, z = resting_half_height(object_spec(o)) + 0.0005;
    if (o.on.empty()) {
      draw(o.name, o.region, footprint_radius(o), o.yaw, &x, &y, &yaw);
    } else {
      const int below = body(o.on);
      const TaskObjectSpec* base = object(o.on);
      const int jb = require_id(model_.get(), mjOBJ_JOINT, o.on + "/joint", "task " + task_.name);
      const double* qb = data_->qpos + model_->jnt_qposadr[jb];
      (void)below;
      x = qb[0];
      y = qb[1];
      z = qb[2] + resting_half_height(object_spec(*base)) + resting_half_height(object_spec(o)) + 0.0005;
      yaw = rng->uniform(o.yaw[0], o.yaw[1]);
    }
    const int j = require_id(model_.get(), mjOBJ_JOINT, o.name + "/joint", "task " + task_.name);
    double* q = data_->qpos + model_->jnt_qposadr[j];
    q[0] = x;
    q[1] = y;
    q[2] = z;
    const auto quat = quat_from_axis_angle({0, 0, 1}, yaw);
    for (int i = 0; i < 4; ++i) q[3 + i] = quat[i];
  }
}

void TabletopEnv::reset(uint64_t seed) {
  Rng rng(seed);
  mj_resetData(model_.get(), data_.get());
  randomize_appearance(&rng);
  place_parts(&rng);
  std::array<double, 7> home{};
  std::copy(std::begin(kJointHome), std::end(kJointHome), home.begin());
  controller_.set_configuration(home, 1.0, data_.get());
  mj_forward(model_.get(), data_.get());
  const std::array<double, 7> start =
      controller_.solve_ik(data_.get(), {task_.start_grip, grip_down_quat(0.0)}, /*iterations=*/60);
  controller_.set_configuration(start, 1.0, data_.get());
  for (Drive& d : drives_) d.phase = rng.uniform(0, 2 * M_PI);
  substep_time_ = 0;
  mj_forward(model_.get(), data_.get());
  const int settle = static_cast<int>(std::lround(kSettleSeconds / model_->opt.timestep));
  for (int i = 0; i < settle; ++i) {
    before_substep();
    mj_step(model_.get(), data_.get());
  }
  mj_forward(model_.get(), data_.get());
  initial_z_.assign(static_cast<size_t>(model_->nbody), 0.0);
  for (int b = 0; b < model_->nbody; ++b) initial_z_[static_cast<size_t>(b)] = data_->xpos[3 * b + 2];
  const auto& instructions = task_.instructions;
  begin_episode(
      instructions[static_cast<size_t>(rng.uniform_int(0, static_cast<int64_t>(instructions.size()) - 1))]);
}

void TabletopEnv::apply_action(const double* action) {
  controller_.apply(task_.action_space, action, data_.get());
}

void TabletopEnv::before_substep() {
  for (const Drive& d : drives_) {
    data_->ctrl[d.actuator] = d.amplitude * std::sin(2 * M_PI * substep_time_ / d.period_s + d.phase);
  }
  substep_time_ += model_->opt.timestep;
}

void TabletopEnv::write_state(float* state) const { controller_.proprio_state(data_.get(), state); }

void TabletopEnv::write_joint_state(float* joints) const {
  const auto q = controller_.joint_positions(data_.get());
  const auto f = controller_.finger_positions(data_.get());
  for (int i = 0; i < 7; ++i) joints[i] = static_cast<float>(q[i]);
  joints[7] = static_cast<float>(f[0]);
  joints[8] = static_cast<float>(f[1]);
}

bool TabletopEnv::success() const {
  for (const BoundPredicate& p : goal_) {
    if (!p.evaluate(model_.get(), data_.get(), initial_z_)) return false;
  }
  return true;
}

double TabletopEnv::staged_reward() const {
  int holding = 0;
  for (const BoundPredicate& p : goal_) holding += p.evaluate(model_.get(), data_.get(), initial_z_) ? 1 : 0;
  return static_cast<double>(holding) / static_cast<double>(goal_.size());
}

}  // namespace fluxvla::sim
