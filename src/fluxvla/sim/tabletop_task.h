// TabletopTask (registered Task "TabletopTask"): a single-arm table-top task declared in YAML —
// the Panda-kinematics arm (panda_arm.h), objects and fixtures placed in named regions with a
// seeded initial-state distribution, language instructions, a goal as a conjunction of predicates
// (predicates.h), a horizon, an optional moving fixture (dynamic tasks), and the scripted expert
// that solves it (a sequence of pick-place / lift / open-drawer steps).
//
//   type: TabletopTask
//   name: cube_on_plate
//   suite: spatial
//   instructions: ["put the red cube on the plate"]
//   regions: {left: {x: [-0.1, 0.05], y: [-0.2, -0.05]}, right: {x: [-0.05, 0.1], y: [0.08, 0.2]}}
//   objects: [{name: cube, shape: box, size: [0.02, 0.02, 0.02], rgba: [0.85, 0.1, 0.1, 1], region: left}]
//   fixtures: [{name: plate, kind: plate, size: [0.08, 0.01, 0], region: right}]
//   goal: [{predicate: On, object: cube, target: plate}]
//   expert: [{kind: pick_place, object: cube, target: plate}]
//   horizon: 200
//
// Initial state (reset(seed)): fixtures then objects in declaration order, each at a uniform
// position in its region and a uniform yaw in its range, rejected while its footprint circle
// comes closer than `min_separation` to one already placed (100 tries, then an Error naming the
// task and the part); objects rest on the table (or stacked parts on what they name in `on`);
// the arm starts with the grip site at `start_grip` pointing down, fingers open; then 0.3 s of
// physics lets everything settle. Lengths in metres, angles in radians.
// Evaluation initial states are seeds kEvalSeedBase + i (i < 50), demonstrations use seeds below
// kEvalSeedBase (task_registry.h).
#pragma once

#include <array>
#include <cmath>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "fluxvla/core/options.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/sim/env.h"
#include "fluxvla/sim/predicates.h"
#include "fluxvla/sim/scene.h"

namespace fluxvla {
template <>
struct EnumTraits<sim::ObjectShape> {
  static std::vector<std::pair<sim::ObjectShape, std::string_view>> names() {
    return {{sim::ObjectShape::kBox, "box"},
            {sim::ObjectShape::kCylinder, "cylinder"},
            {sim::ObjectShape::kSphere, "sphere"}};
  }
};
template <>
struct EnumTraits<sim::FixtureKind> {
  static std::vector<std::pair<sim::FixtureKind, std::string_view>> names() {
    return {{sim::FixtureKind::kPlate, "plate"},
            {sim::FixtureKind::kBin, "bin"},
            {sim::FixtureKind::kDrawer, "drawer"},
            {sim::FixtureKind::kLidBox, "lid_box"}};
  }
};
template <>
struct EnumTraits<sim::ActionSpace> {
  static std::vector<std::pair<sim::ActionSpace, std::string_view>> names() {
    return {{sim::ActionSpace::kDeltaEef, "delta_eef"}, {sim::ActionSpace::kJointPosition, "joint_position"}};
  }
};
}  // namespace fluxvla

namespace fluxvla::sim {

struct RegionSpec {
  std::array<double, 2> x = {-0.1, 0.1};
  std::array<double, 2> y = {-0.1, 0.1};
  template <class V>
  void visit(V& v) {
    v.field("x", &x,
            "[min, max] of the part's centre along x (m; the table centre is 0, the robot at -0.56).");
    v.field("y", &y, "[min, max] along y (m).");
  }
  void validate() const;
};

struct TaskObjectSpec {
  std::string name;
  ObjectShape shape = ObjectShape::kBox;
  std::array<double, 3> size = {0.02, 0.02, 0.02};
  std::array<double, 4> rgba = {0.85, 0.1, 0.1, 1.0};
  std::vector<std::array<double, 4>> palette;  // colour options for randomize_colors
  double mass = 0.05;
  double friction = 1.0;
  std::string region;
  std::string on;  // rest on this object instead of the table (stacked starts)
  std::array<double, 2> yaw = {-M_PI, M_PI};
  template <class V>
  void visit(V& v) {
    v.required("name", &name, "Body name (used by goals, the expert and privileged poses).");
    v.field("shape", &shape, "box | cylinder | sphere.");
    v.field("size", &size,
            "box: half sizes [x, y, z]; cylinder: [radius, half height, -]; sphere: [radius, -, -] (m).");
    v.field("rgba", &rgba, "Colour.");
    v.field("palette", &palette, "Colours drawn from when the env randomizes colours (empty: keep rgba).");
    v.field("mass", &mass, "kg.");
    v.field("friction", &friction, "Sliding friction coefficient.");
    v.field("region", &region, "Name of the region (in `regions`) its centre is drawn from.");
    v.field("on", &on, "Start resting on this object (placed earlier) instead of the table.");
    v.field("yaw", &yaw, "[min, max] yaw about z at reset (rad).");
  }
  void validate() const;
};

struct MotionSpec {
  std::array<double, 3> axis = {0, 1, 0};
  double amplitude = 0.0;  // m; 0 = static
  double period_s = 4.0;
  template <class V>
  void visit(V& v) {
    v.field("axis", &axis, "Direction of the sinusoidal motion (world frame).");
    v.field("amplitude", &amplitude, "Peak displacement (m); 0: the fixture does not move.");
    v.field("period_s", &period_s, "Period (s); the phase is drawn per episode.");
  }
};

struct TaskFixtureSpec {
  std::string name;
  FixtureKind kind = FixtureKind::kPlate;
  std::array<double, 3> size = {0.08, 0.01, 0.0};
  std::array<double, 4> rgba = {0.9, 0.9, 0.92, 1.0};
  std::string region;
  std::array<double, 2> yaw = {0.0, 0.0};
  MotionSpec motion;
  template <class V>
  void visit(V& v) {
    v.required("name", &name, "Body name.");
    v.field("kind", &kind, "plate | bin | drawer | lid_box.");
    v.field("size", &size,
            "plate: [radius, height, -]; bin: [inner half x, inner half y, wall height]; drawer / lid_box: "
            "half extents [x, y, z] (m).");
    v.field("rgba", &rgba, "Colour.");
    v.field("region", &region, "Region its centre is drawn from.");
    v.field("yaw", &yaw, "[min, max] yaw at reset (rad).");
    v.field("motion", &motion, "Sinusoidal motion along an axis (dynamic tasks).");
  }
  void validate() const;
};

enum class ExpertStepKind { kPickPlace, kLift, kOpenDrawer };

}  // namespace fluxvla::sim

namespace fluxvla {
template <>
struct EnumTraits<sim::ExpertStepKind> {
  static std::vector<std::pair<sim::ExpertStepKind, std::string_view>> names() {
    return {{sim::ExpertStepKind::kPickPlace, "pick_place"},
            {sim::ExpertStepKind::kLift, "lift"},
            {sim::ExpertStepKind::kOpenDrawer, "open_drawer"}};
  }
};
}  // namespace fluxvla

namespace fluxvla::sim {

struct ExpertStepSpec {
  ExpertStepKind kind = ExpertStepKind::kPickPlace;
  std::string object;                     // pick_place / lift: the object; open_drawer: the drawer fixture
  std::string target;                     // pick_place: the object or fixture to place on / in
  std::array<double, 2> offset = {0, 0};  // place point relative to the target's centre (m, target frame)
  template <class V>
  void visit(V& v) {
    v.field("kind", &kind, "pick_place | lift | open_drawer.");
    v.field("object", &object, "The object to pick (pick_place, lift) or the drawer fixture (open_drawer).");
    v.field("target", &target, "pick_place: where to put it (a plate, bin or object).");
    v.field("offset", &offset,
            "pick_place: [x, y] of the place point from the target's centre, in its frame (m).");
  }
  void validate() const;
};

struct TabletopTaskOptions {
  std::string name;
  std::string suite = "custom";
  std::string description;
  std::vector<std::string> instructions;
  int64_t horizon = 300;
  double control_hz = 20;
  ActionSpace action_space = ActionSpace::kDeltaEef;
  std::vector<std::string> cameras = {"agentview", "robot/wrist"};
  std::map<std::string, RegionSpec> regions;
  std::vector<TaskObjectSpec> objects;
  std::vector<TaskFixtureSpec> fixtures;
  std::vector<PredicateSpec> goal;
  std::vector<ExpertStepSpec> expert;
  double min_separation = 0.03;
  std::array<double, 3> start_grip = {-0.12, 0.0, 0.22};
  CameraSpec agentview = {"agentview", {0.7, 0.0, 0.5}, {-0.2, 0.0, 0.02}, 50};

  template <class V>
  void visit(V& v) {
    v.required("name", &name, "Task name (datasets, evaluation reports).");
    v.field("suite", &suite, "Suite the task belongs to (spatial, object, goal, long, dynamic, ...).");
    v.field("description", &description, "One line for `fluxvla sim list`.");
    v.required("instructions", &instructions, "Language instructions; each episode draws one (seeded).");
    v.field("horizon", &horizon, "Control steps before an episode fails.");
    v.field("control_hz", &control_hz, "Actions per second (the dataset fps); a divisor of 500 Hz physics.");
    v.field("action_space", &action_space, "delta_eef (7-D, LIBERO scaling) | joint_position (8-D).");
    v.field("cameras", &cameras, "Rendered cameras (model names: agentview, robot/wrist).");
    v.field("regions", &regions, "Named placement regions on the table.");
    v.field("objects", &objects, "Movable objects.");
    v.field("fixtures", &fixtures, "Static or articulated fixtures (plate, bin, drawer, lid_box).");
    v.required("goal", &goal, "Success: all of these predicates hold.");
    v.required("expert", &expert, "The scripted expert's steps, in order.");
    v.field("min_separation", &min_separation, "Minimum gap between parts' footprints at reset (m).");
    v.field("start_grip", &start_grip, "Grip-site position at reset (m); the gripper points down.");
    v.field("agentview", &agentview, "The scene camera (name agentview).");
  }
  void validate() const;
};

class TabletopTask final : public Task {
 public:
  using Options = TabletopTaskOptions;
  explicit TabletopTask(Options options);

  const TaskInfo& info() const override { return info_; }
  std::unique_ptr<Env> make_env(const EnvOptions& options) const override;
  std::string scene_mjcf() const override;
  std::string scene_mjcf_at(uint64_t seed) const override;
  const Options& options() const { return options_; }

 private:
  // The task's scene; fixtures at `fixture_poses` ({x, y, z, yaw} by name) when given, else at
  // the origin (reset places them).
  SceneBuilder compose(const std::map<std::string, std::array<double, 4>>* fixture_poses) const;

  Options options_;
  TaskInfo info_;
  ModelPtr model_;  // compiled once; every env copies it
  std::string mjcf_;
};

}  // namespace fluxvla::sim
