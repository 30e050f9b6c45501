// Scene composition with MuJoCo's mjSpec: a table, objects, fixtures, cameras and lights added
// programmatically, then compiled (DESIGN.md: MuJoCo 4 scene composition; issue 14).
//
// Frame: world z up, the table top is the plane z = 0, the robot base sits on it at x < 0 facing
// +x; lengths in metres, angles in radians, masses in kg. Every part is named (`name`, and for
// parts with several geoms `name/<part>`), so tasks, predicates and experts find them by name.
//
//   SceneBuilder scene("pick_cube");
//   scene.add_table({});
//   scene.add_object({.name = "cube", .shape = ObjectShape::kBox, .size = {0.02, 0.02, 0.02}});
//   scene.add_camera({.name = "agentview", .pos = {0.6, 0, 0.5}, .target = {0, 0, 0}});
//   ModelPtr model = scene.compile();
//
// Objects are free bodies placed at the origin; tasks set their poses in mjData (qpos) at reset.
// Fixtures are static (welded to the world) except their articulated parts: the drawer slides on
// a slide joint `<name>/slide`, a lid turns on a hinge `<name>/hinge`.
// Physics defaults (PhysicsOptions): 2 ms steps, implicitfast, elliptic friction cones with
// impratio 10 (stable grasps of light objects), gravity compensation on robot links.
// Thread-safety: a builder is used by one thread; the compiled model is immutable.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "fluxvla/sim/mujoco_handles.h"

namespace fluxvla::sim {

struct PhysicsOptions {
  double timestep_s = 0.002;
  double impratio = 10.0;
  bool elliptic_cones = true;
};

struct TableSpec {
  std::array<double, 2> half_extent = {0.45, 0.6};  // x, y of the top (m)
  double thickness = 0.05;
  double height = 0.8;  // floor at z = -height
  std::array<float, 4> rgba = {0.62f, 0.50f, 0.38f, 1.0f};
  double friction = 1.0;
};

enum class ObjectShape { kBox, kCylinder, kSphere };

struct ObjectSpec {
  std::string name;
  ObjectShape shape = ObjectShape::kBox;
  // box: half sizes x, y, z; cylinder: radius, half height; sphere: radius.
  std::array<double, 3> size = {0.02, 0.02, 0.02};
  std::array<float, 4> rgba = {0.8f, 0.1f, 0.1f, 1.0f};
  double mass = 0.05;
  double friction = 1.0;
};

// Half height of an object resting upright on the table (its centre's height above z = 0).
double resting_half_height(const ObjectSpec& object);

enum class FixtureKind { kPlate, kBin, kDrawer, kLidBox };

struct FixtureSpec {
  std::string name;
  FixtureKind kind = FixtureKind::kPlate;
  std::array<double, 3> pos = {0, 0, 0};  // centre of its footprint on the table
  double yaw = 0;
  // plate: radius, rim height; bin: inner half x, inner half y, wall height;
  // drawer: cabinet half x, half y, half z; lid box: half x, half y, half z.
  std::array<double, 3> size = {0.08, 0.008, 0.0};
  std::array<float, 4> rgba = {0.9f, 0.9f, 0.92f, 1.0f};
};

struct CameraSpec {
  std::string name;
  std::array<double, 3> pos = {0.6, 0.0, 0.5};
  std::array<double, 3> target = {0.0, 0.0, 0.0};  // looked at (world frame)
  double fovy_deg = 45;
  template <class V>  // config fields (core/options.h)
  void visit(V& v) {
    v.field("name", &name, "Camera name in the model.");
    v.field("pos", &pos, "Position (m, world frame).");
    v.field("target", &target, "The point it looks at (m, world frame).");
    v.field("fovy_deg", &fovy_deg, "Vertical field of view (degrees).");
  }
};

class SceneBuilder {
 public:
  explicit SceneBuilder(std::string name, const PhysicsOptions& physics = {});

  mjSpec* spec() { return spec_.get(); }
  mjsBody* world();
  const std::string& name() const { return name_; }

  void add_table(const TableSpec& table);
  mjsBody* add_object(const ObjectSpec& object);
  mjsBody* add_fixture(const FixtureSpec& fixture);
  void add_camera(const CameraSpec& camera);
  // A directional light from above plus a weaker fill light; `intensity` scales both.
  void add_lights(double intensity = 1.0);

  // Compiles (throws FormatError naming the scene on MuJoCo errors).
  ModelPtr compile();
  // The scene as MJCF text (`fluxvla sim export`).
  std::string to_mjcf();

 private:
  std::string name_;
  SpecPtr spec_;
};

// Sets a camera / site orientation so that it looks from `pos` at `target` (MuJoCo cameras look
// along their frame's -z with +y up): the xyaxes of that frame, world z as "up".
std::array<double, 6> look_at_xyaxes(const std::array<double, 3>& pos, const std::array<double, 3>& target);

}  // namespace fluxvla::sim
