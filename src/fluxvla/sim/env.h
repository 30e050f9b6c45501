// The simulation contracts: Task (a registered, immutable task definition), Env (one episode's
// mutable state: a private model copy, mjData, renderer) and Expert (a scripted policy with
// privileged access to its Env).
//
//   auto task = registry.build<sim::Task>(config, "task");
//   auto env = task->make_env({.image_width = 224, .image_height = 224});
//   env->reset(seed);                       // samples the initial state; instruction() is set
//   auto expert = env->make_expert({});
//   Sample obs; std::vector<double> a(env->info().action_dim);
//   while (true) {
//     env->observe(&obs);                   // images, state, privileged poses, task string
//     if (!expert->act(*env, a.data())) break;
//     const StepResult r = env->step(a);    // one control period of physics
//     if (r.success || r.done) break;
//   }
//
// Observation keys (DESIGN.md section 5, per frame, no time axis):
//   observation.images.<camera>            uint8 [H, W, 3] (agentview, wrist, ...)
//   observation.state                      float32 [state_dim] (single arm: LIBERO's 8-D grip
//                                          position, rotation vector, finger positions)
//   observation.joint_state                float32 [joint_dim] (arm joints + fingers, rad / m)
//   observation.privileged.object_poses    float32 [7 * objects] (position, quaternion w x y z of
//                                          each task object, in info().objects order)
//   task                                   string: the episode's instruction
// Determinism: reset(seed) fully determines the episode's initial state, domain randomization
// and instruction; stepping is deterministic (MuJoCo, one thread), so the same seed and actions
// give bit-identical observations on the same build.
// Thread-safety: an Env is used by one thread (it owns a GL context when it renders); Tasks are
// immutable and shared.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fluxvla/core/rng.h"
#include "fluxvla/core/sample.h"
#include "fluxvla/sim/arm_controller.h"
#include "fluxvla/sim/mujoco_handles.h"
#include "fluxvla/sim/renderer.h"

namespace fluxvla::sim {

struct TaskInfo {
  std::string name;
  std::string suite;
  std::string description;
  std::string robot_type;  // LeRobot info.json robot_type
  ActionSpace action_space = ActionSpace::kDeltaEef;
  int action_dim = 7;
  int state_dim = 8;
  int joint_dim = 9;
  int horizon = 300;                      // control steps before an episode ends unsuccessfully
  double control_hz = 20;                 // actions per second (= dataset fps)
  std::vector<std::string> cameras;       // default cameras (model camera names)
  std::vector<std::string> objects;       // bodies whose poses are the privileged observation
  std::vector<std::string> fixtures;      // static / articulated parts placed at reset
  std::vector<std::string> instructions;  // language templates (one per episode, by seed)
  std::vector<std::string> action_names;  // per action dimension, for info.json
  std::vector<std::string> state_names;
};

struct EnvOptions {
  std::optional<std::vector<std::string>> cameras;  // null: the task's; empty: render nothing
  int image_width = 224;
  int image_height = 224;
  GlBackend gl = GlBackend::kAuto;
  // Domain randomization at reset (seeded): object colours within their palettes, light
  // intensity, camera position jitter (m), object mass and friction (relative: 0.2 = +-20%).
  bool randomize_colors = false;
  double light_jitter = 0.0;
  double camera_jitter = 0.0;
  double mass_jitter = 0.0;
  double friction_jitter = 0.0;
};

struct StepResult {
  double reward = 0;  // staged reward: completed stages / stages (1 = the goal holds)
  bool success = false;
  bool done = false;  // success or the horizon was reached
};

struct ExpertOptions {
  double waypoint_noise = 0.0;  // std of Gaussian noise on each waypoint (m)
  double action_noise = 0.0;    // std of Gaussian noise added to each action (normalized units)
  uint64_t seed = 0;
};

class Env;

// The observation name of a model camera: the part after the last '/' ("robot/wrist" -> "wrist").
std::string observation_camera_name(const std::string& model_name);

// A scripted policy. act() writes the next action (info().action_dim values) and returns false
// when it gives up (a phase timed out): the episode then counts as a failure.
class Expert {
 public:
  virtual ~Expert() = default;
  virtual bool act(Env& env, double* action) = 0;
  // The current phase ("approach", "descend", ...), for logs and tests.
  virtual std::string phase() const = 0;
};

class Env {
 public:
  virtual ~Env();
  Env(const Env&) = delete;
  Env& operator=(const Env&) = delete;

  virtual void reset(uint64_t seed) = 0;
  // Applies `action` (info().action_dim values) for one control period. Throws InvalidArgument
  // on a wrong length or a non-finite value (the state is unchanged then).
  StepResult step(std::span<const double> action);
  // The current observation (see the file comment). Arrays already in `out` with the right
  // shape are overwritten in place (no allocation in a rollout loop), so a consumer that keeps
  // shallow copies of them (Sample copies are shallow) must pass a fresh Sample per frame.
  void observe(Sample* out);
  virtual bool success() const = 0;
  virtual std::unique_ptr<Expert> make_expert(const ExpertOptions& options) const = 0;

  const TaskInfo& info() const { return info_; }
  const std::string& instruction() const { return instruction_; }
  int64_t steps() const { return steps_; }
  double time_s() const { return static_cast<double>(steps_) / info_.control_hz; }
  const mjModel* model() const { return model_.get(); }
  const mjData* data() const { return data_.get(); }
  mjData* mutable_data() { return data_.get(); }
  const std::vector<std::string>& cameras() const { return camera_names_; }
  // Renders one camera of the current state (for `fluxvla sim view`): uint8 [H, W, 3].
  void render(const std::string& camera, Array* rgb);
  // Overwrites the physics state with another simulator's (same MJCF: qpos and qvel in this
  // model's layout) and sets the step counter, then mj_forward: lets this env's expert act on
  // an external env it mirrors (eval's MirroredExpert). InvalidArgument on a size mismatch.
  void mirror_physics(std::span<const double> qpos, std::span<const double> qvel, int64_t steps);
  // World poses (x, y, z, qw, qx, qy, qz) of info().objects then info().fixtures: what reset()
  // placed (configs/sim/eval_states/ pins them for the evaluation seeds).
  std::vector<double> part_poses() const;

 protected:
  // `model`: the env's own copy (domain randomization edits it). Cameras resolved here.
  Env(TaskInfo info, ModelPtr model, const EnvOptions& options);

  virtual void apply_action(const double* action) = 0;
  // Called after every physics substep (e.g. to drive moving fixtures).
  virtual void before_substep() {}
  virtual void write_state(float* state) const = 0;
  virtual void write_joint_state(float* joints) const = 0;
  virtual double staged_reward() const = 0;
  // Resets counters and the instruction; for reset() implementations.
  void begin_episode(std::string instruction);

  TaskInfo info_;
  EnvOptions options_;
  ModelPtr model_;
  DataPtr data_;
  int substeps_ = 1;
  std::vector<int> object_bodies_;

 private:
  std::vector<std::string> camera_names_;  // observation names (prefix stripped)
  std::vector<int> camera_ids_;
  std::unique_ptr<CameraRenderer> renderer_;
  std::string instruction_;
  int64_t steps_ = 0;
  bool succeeded_ = false;
};

// The task's camera names (as its info lists them) for observation camera names a policy reads
// ("wrist" -> "robot/wrist"). ConfigError naming the task and the cameras it has otherwise.
std::vector<std::string> resolve_cameras(const TaskInfo& info,
                                         const std::vector<std::string>& observation_names);

// The action that holds the robot still (runtime holds, underruns, synchronous inference):
// delta-EEF: zero motion with the gripper of `action` as it was (open when `action` is empty);
// joint position: `action` unchanged, or when empty the state (`state`, when it has the action's
// size) or zeros.
void hold_action(const TaskInfo& info, const Array* state, std::vector<double>* action);

class Task {
 public:
  static constexpr std::string_view kRegistryCategory = "Task";
  virtual ~Task() = default;
  virtual const TaskInfo& info() const = 0;
  virtual std::unique_ptr<Env> make_env(const EnvOptions& options) const = 0;
  // The compiled scene as MJCF (`fluxvla sim export`).
  virtual std::string scene_mjcf() const = 0;
  // The scene as reset(seed) leaves it: fixtures at their drawn poses and a keyframe "initial"
  // holding that episode's qpos and ctrl (load it in any MuJoCo viewer to see the seed's start).
  virtual std::string scene_mjcf_at(uint64_t seed) const = 0;
};

}  // namespace fluxvla::sim
