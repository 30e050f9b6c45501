#include "fluxvla/sim/scene.h"

#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::sim {

namespace {

void set3(double* dst, const std::array<double, 3>& v) {
  for (int i = 0; i < 3; ++i) dst[i] = v[i];
}
void set_rgba(float* dst, const std::array<float, 4>& c) {
  for (int i = 0; i < 4; ++i) dst[i] = c[i];
}

mjsGeom* add_box(mjsBody* body, const std::string& name, const std::array<double, 3>& half,
                 const std::array<double, 3>& pos, const std::array<float, 4>& rgba) {
  mjsGeom* g = mjs_addGeom(body, nullptr);
  if (!name.empty()) set_name(g->element, name);
  g->type = mjGEOM_BOX;
  set3(g->size, half);
  set3(g->pos, pos);
  set_rgba(g->rgba, rgba);
  return g;
}

// A static body at `pos` turned by `yaw` about z.
mjsBody* static_body(mjsBody* world, const std::string& name, const std::array<double, 3>& pos, double yaw) {
  mjsBody* b = mjs_addBody(world, nullptr);
  set_name(b->element, name);
  set3(b->pos, pos);
  const auto q = quat_from_axis_angle({0, 0, 1}, yaw);
  for (int i = 0; i < 4; ++i) b->quat[i] = q[i];
  return b;
}

std::array<double, 3> cross(const std::array<double, 3>& a, const std::array<double, 3>& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
std::array<double, 3> normalized(std::array<double, 3> v) {
  const double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  if (n < 1e-12) throw InvalidArgument("look_at: position and target coincide");
  for (double& x : v) x /= n;
  return v;
}

}  // namespace

double resting_half_height(const ObjectSpec& object) {
  switch (object.shape) {
    case ObjectShape::kBox: return object.size[2];
    case ObjectShape::kCylinder: return object.size[1];
    case ObjectShape::kSphere: return object.size[0];
  }
  return object.size[2];
}

std::array<double, 6> look_at_xyaxes(const std::array<double, 3>& pos, const std::array<double, 3>& target) {
  const auto forward = normalized({target[0] - pos[0], target[1] - pos[1], target[2] - pos[2]});
  std::array<double, 3> right = cross(forward, {0, 0, 1});
  if (std::sqrt(right[0] * right[0] + right[1] * right[1] + right[2] * right[2]) < 1e-9) right = {0, -1, 0};
  right = normalized(right);
  const std::array<double, 3> back = {-forward[0], -forward[1], -forward[2]};
  const std::array<double, 3> up = cross(back, right);
  return {right[0], right[1], right[2], up[0], up[1], up[2]};
}

SceneBuilder::SceneBuilder(std::string name, const PhysicsOptions& physics)
    : name_(std::move(name)), spec_(make_spec()) {
  mjSpec* s = spec_.get();
  mjs_setString(s->modelname, name_.c_str());
  s->compiler.degree = 0;  // radians everywhere (MJCF's default is degrees)
  s->compiler.autolimits = 1;
  s->compiler.fusestatic = 0;  // fixtures stay bodies: tasks move them at reset
  s->option.timestep = physics.timestep_s;
  s->option.integrator = mjINT_IMPLICITFAST;
  s->option.cone = physics.elliptic_cones ? mjCONE_ELLIPTIC : mjCONE_PYRAMIDAL;
  s->option.impratio = physics.impratio;
  s->visual.headlight.ambient[0] = s->visual.headlight.ambient[1] = s->visual.headlight.ambient[2] = 0.25f;
  s->visual.headlight.diffuse[0] = s->visual.headlight.diffuse[1] = s->visual.headlight.diffuse[2] = 0.45f;
}

mjsBody* SceneBuilder::world() { return mjs_findBody(spec_.get(), "world"); }

void SceneBuilder::add_table(const TableSpec& t) {
  mjsBody* w = world();
  mjsGeom* floor = mjs_addGeom(w, nullptr);
  set_name(floor->element, "floor");
  floor->type = mjGEOM_PLANE;
  floor->size[0] = floor->size[1] = 3;
  floor->size[2] = 0.1;
  floor->pos[2] = -t.height;
  set_rgba(floor->rgba, {0.35f, 0.36f, 0.38f, 1.0f});
  // A wall behind the robot, so camera backgrounds are not black (visual only).
  mjsGeom* wall = add_box(w, "wall", {0.02, 3, 1.5}, {-1.4, 0, 0.7 - t.height}, {0.72f, 0.74f, 0.78f, 1.0f});
  wall->contype = wall->conaffinity = 0;
  mjsGeom* top = add_box(w, "table", {t.half_extent[0], t.half_extent[1], t.thickness / 2},
                         {0, 0, -t.thickness / 2}, t.rgba);
  top->friction[0] = t.friction;
  const double leg_half = (t.height - t.thickness) / 2;
  for (int i = 0; i < 4; ++i) {
    const double x = (i % 2 ? 1 : -1) * (t.half_extent[0] - 0.04),
                 y = (i / 2 ? 1 : -1) * (t.half_extent[1] - 0.04);
    mjsGeom* leg = add_box(w, fmt::format("table/leg{}", i), {0.025, 0.025, leg_half},
                           {x, y, -t.thickness - leg_half}, {0.3f, 0.25f, 0.2f, 1.0f});
    leg->contype = leg->conaffinity = 0;
  }
}

mjsBody* SceneBuilder::add_object(const ObjectSpec& o) {
  if (o.name.empty()) throw InvalidArgument(fmt::format("scene '{}': an object needs a name", name_));
  mjsBody* b = mjs_addBody(world(), nullptr);
  set_name(b->element, o.name);
  // Parked above the table until the task places it (distinct heights: no overlap at qpos0).
  int count = 0;
  for (mjsElement* e = mjs_firstElement(spec_.get(), mjOBJ_BODY); e; e = mjs_nextElement(spec_.get(), e))
    ++count;
  b->pos[0] = 0;
  b->pos[1] = 0;
  b->pos[2] = 1.0 + 0.15 * count;
  mjsJoint* j = mjs_addFreeJoint(b);
  set_name(j->element, o.name + "/joint");
  j->damping[0] = 0.0;
  mjsGeom* g = mjs_addGeom(b, nullptr);
  set_name(g->element, o.name);
  switch (o.shape) {
    case ObjectShape::kBox: g->type = mjGEOM_BOX; break;
    case ObjectShape::kCylinder: g->type = mjGEOM_CYLINDER; break;
    case ObjectShape::kSphere: g->type = mjGEOM_SPHERE; break;
  }
  set3(g->size, o.size);
  set_rgba(g->rgba, o.rgba);
  g->mass = o.mass;
  g->friction[0] = o.friction;
  g->friction[1] = 0.01;
  g->friction[2] = 0.001;
  g->condim = 4;  // torsional friction: a pinched object does not spin out of the grasp
  g->priority = 1;
  return b;
}

mjsBody* SceneBuilder::add_fixture(const FixtureSpec& f) {
  if (f.name.empty()) throw InvalidArgument(fmt::format("scene '{}': a fixture needs a name", name_));
  const auto& s = f.size;
  mjsBody* w = world();
  switch (f.kind) {
    case FixtureKind::kPlate: {
      mjsBody* b = static_body(w, f.name, f.pos, f.yaw);
      mjsGeom* g = mjs_addGeom(b, nullptr);
      set_name(g->element, f.name);
      g->type = mjGEOM_CYLINDER;
      g->size[0] = s[0];
      g->size[1] = s[1] / 2;
      g->pos[2] = s[1] / 2;
      set_rgba(g->rgba, f.rgba);
      return b;
    }
    case FixtureKind::kBin: {
      const double wall = 0.008, hx = s[0], hy = s[1], h = s[2];
      mjsBody* b = static_body(w, f.name, f.pos, f.yaw);
      add_box(b, f.name + "/bottom", {hx + wall, hy + wall, wall / 2}, {0, 0, wall / 2}, f.rgba);
      add_box(b, f.name + "/wall0", {wall / 2, hy + wall, h / 2}, {hx + wall / 2, 0, h / 2}, f.rgba);
      add_box(b, f.name + "/wall1", {wall / 2, hy + wall, h / 2}, {-hx - wall / 2, 0, h / 2}, f.rgba);
      add_box(b, f.name + "/wall2", {hx, wall / 2, h / 2}, {0, hy + wall / 2, h / 2}, f.rgba);
      add_box(b, f.name + "/wall3", {hx, wall / 2, h / 2}, {0, -hy - wall / 2, h / 2}, f.rgba);
      return b;
    }
    case FixtureKind::kDrawer: {
      // Cabinet open toward -x (the robot); the drawer slides out along -x by up to 80% of its depth.
      const double wall = 0.01, hx = s[0], hy = s[1], hz = s[2];
      mjsBody* cab = static_body(w, f.name, f.pos, f.yaw);
      const std::array<float, 4> body_rgba = f.rgba;
      add_box(cab, f.name + "/top", {hx, hy, wall / 2}, {0, 0, 2 * hz - wall / 2}, body_rgba);
      add_box(cab, f.name + "/base", {hx, hy, wall / 2}, {0, 0, wall / 2}, body_rgba);
      add_box(cab, f.name + "/side0", {hx, wall / 2, hz}, {0, hy - wall / 2, hz}, body_rgba);
      add_box(cab, f.name + "/side1", {hx, wall / 2, hz}, {0, -hy + wall / 2, hz}, body_rgba);
      add_box(cab, f.name + "/back", {wall / 2, hy, hz}, {hx - wall / 2, 0, hz}, body_rgba);
      mjsBody* drawer = mjs_addBody(cab, nullptr);
      set_name(drawer->element, f.name + "/drawer");
      drawer->pos[2] = wall;
      mjsJoint* slide = mjs_addJoint(drawer, nullptr);
      set_name(slide->element, f.name + "/slide");
      slide->type = mjJNT_SLIDE;
      slide->axis[0] = -1;  // every component: the default axis is (0, 0, 1)
      slide->axis[1] = 0;
      slide->axis[2] = 0;
      slide->range[0] = 0;
      slide->range[1] = 0.8 * 2 * hx;
      slide->limited = mjLIMITED_TRUE;
      slide->damping[0] = 4.0;
      slide->armature = 0.05;
      const double dx = hx - wall - 0.002, dy = hy - wall - 0.004, dz = hz - wall - 0.004;
      const std::array<float, 4> drawer_rgba = {0.85f * f.rgba[0], 0.85f * f.rgba[1], 0.85f * f.rgba[2],
                                                1.0f};
      add_box(drawer, f.name + "/drawer_bottom", {dx, dy, wall / 4}, {0, 0, wall / 4}, drawer_rgba)->mass =
          0.3;
      add_box(drawer, f.name + "/drawer_back", {wall / 4, dy, dz * 0.6}, {dx, 0, dz * 0.6}, drawer_rgba)
          ->mass = 0.1;
      add_box(drawer, f.name + "/drawer_side0", {dx, wall / 4, dz * 0.6}, {0, dy, dz * 0.6}, drawer_rgba)
          ->mass = 0.1;
      add_box(drawer, f.name + "/drawer_side1", {dx, wall / 4, dz * 0.6}, {0, -dy, dz * 0.6}, drawer_rgba)
          ->mass = 0.1;
      // The front panel closes the cabinet's opening from outside; a knob stands on its top edge,
      // above the cabinet, so a gripper pointing down can pinch it (the hand is too wide to reach
      // a bar on the face).
      const double front_x = -hx - wall / 2, front_half_z = hz - wall / 2;
      add_box(drawer, f.name + "/front", {wall / 2, hy, front_half_z}, {front_x, 0, front_half_z - wall / 2},
              drawer_rgba)
          ->mass = 0.2;
      const double knob_half_z = 0.02, knob_z = 2 * front_half_z - wall / 2 + knob_half_z;
      mjsGeom* knob = add_box(drawer, f.name + "/handle", {0.006, 0.03, knob_half_z}, {front_x, 0, knob_z},
                              {0.2f, 0.2f, 0.22f, 1});
      knob->mass = 0.05;
      knob->friction[0] = 1.5;
      mjsSite* site = mjs_addSite(drawer, nullptr);
      set_name(site->element, f.name + "/handle_site");
      site->pos[0] = front_x;
      site->pos[2] = knob_z + 0.006;
      site->size[0] = 0.005;
      site->rgba[3] = 0;
      return cab;
    }
    case FixtureKind::kLidBox: {
      // A box whose lid turns about the back edge (+x side) on hinge `<name>/hinge` (0 = closed).
      const double wall = 0.008, hx = s[0], hy = s[1], hz = s[2];
      mjsBody* b = static_body(w, f.name, f.pos, f.yaw);
      add_box(b, f.name + "/bottom", {hx, hy, wall / 2}, {0, 0, wall / 2}, f.rgba);
      add_box(b, f.name + "/wall0", {wall / 2, hy, hz}, {hx - wall / 2, 0, hz}, f.rgba);
      add_box(b, f.name + "/wall1", {wall / 2, hy, hz}, {-hx + wall / 2, 0, hz}, f.rgba);
      add_box(b, f.name + "/wall2", {hx, wall / 2, hz}, {0, hy - wall / 2, hz}, f.rgba);
      add_box(b, f.name + "/wall3", {hx, wall / 2, hz}, {0, -hy + wall / 2, hz}, f.rgba);
      mjsBody* lid = mjs_addBody(b, nullptr);
      set_name(lid->element, f.name + "/lid");
      lid->pos[0] = hx;
      lid->pos[2] = 2 * hz;
      mjsJoint* hinge = mjs_addJoint(lid, nullptr);
      set_name(hinge->element, f.name + "/hinge");
      hinge->type = mjJNT_HINGE;
      hinge->axis[0] = 0;  // every component: the default axis is (0, 0, 1)
      hinge->axis[1] = 1;  // positive angle lifts the front edge
      hinge->axis[2] = 0;
      hinge->range[0] = 0;
      hinge->range[1] = 2.0;
      hinge->limited = mjLIMITED_TRUE;
      hinge->damping[0] = 0.05;
      const std::array<float, 4> lid_rgba = {f.rgba[0] * 0.8f, f.rgba[1] * 0.8f, f.rgba[2] * 0.8f, 1};
      add_box(lid, f.name + "/lid_plate", {hx, hy, wall / 2}, {-hx, 0, wall / 2}, lid_rgba)->mass = 0.1;
      mjsGeom* knob = add_box(lid, f.name + "/knob", {0.01, 0.02, 0.01}, {-2 * hx + 0.02, 0, wall + 0.01},
                              {0.2f, 0.2f, 0.22f, 1});
      knob->mass = 0.01;
      return b;
    }
  }
  throw InvalidArgument("unknown fixture kind");
}

void SceneBuilder::add_camera(const CameraSpec& c) {
  mjsCamera* cam = mjs_addCamera(world(), nullptr);
  set_name(cam->element, c.name);
  set3(cam->pos, c.pos);
  cam->alt.type = mjORIENTATION_XYAXES;
  const auto xy = look_at_xyaxes(c.pos, c.target);
  for (int i = 0; i < 6; ++i) cam->alt.xyaxes[i] = xy[i];
  cam->fovy = c.fovy_deg;
}

void SceneBuilder::add_lights(double intensity) {
  const float k = static_cast<float>(intensity);
  mjsLight* key = mjs_addLight(world(), nullptr);
  set_name(key->element, "light/key");
  key->type = mjLIGHT_DIRECTIONAL;
  key->pos[0] = 0.3;
  key->pos[2] = 2.0;
  key->dir[0] = -0.3;
  key->dir[2] = -1.0;
  key->diffuse[0] = key->diffuse[1] = key->diffuse[2] = 0.6f * k;
  key->specular[0] = key->specular[1] = key->specular[2] = 0.2f;
  key->castshadow = 0;
  mjsLight* fill = mjs_addLight(world(), nullptr);
  set_name(fill->element, "light/fill");
  fill->type = mjLIGHT_DIRECTIONAL;
  fill->pos[0] = -1.0;
  fill->pos[2] = 1.5;
  fill->dir[0] = 1.0;
  fill->dir[2] = -0.6;
  fill->diffuse[0] = fill->diffuse[1] = fill->diffuse[2] = 0.25f * k;
  fill->castshadow = 0;
}

ModelPtr SceneBuilder::compile() { return compile_spec(spec_.get(), fmt::format("scene '{}'", name_)); }

std::string SceneBuilder::to_mjcf() { return spec_to_mjcf(spec_.get(), fmt::format("scene '{}'", name_)); }

}  // namespace fluxvla::sim
