#include "fluxvla/sim/panda_arm.h"

#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::sim {

namespace {

struct LinkGeometry {
  std::array<double, 3> pos;   // origin in the parent link's frame
  std::array<double, 4> quat;  // orientation in the parent link's frame
  double lower, upper;         // joint range (rad)
  double mass;                 // kg
  double kp, kv, max_force;    // servo gains (N m / rad, N m s / rad) and torque limit (N m)
};

constexpr double kHalf = 0.70710678118654752;

// The Panda's published kinematic chain: each link's frame relative to its parent, with its joint
// about the link's z axis.
const LinkGeometry kLinks[7] = {
    {{0, 0, 0.333}, {1, 0, 0, 0}, -2.8973, 2.8973, 4.97, 4500, 450, 87},
    {{0, 0, 0}, {kHalf, -kHalf, 0, 0}, -1.7628, 1.7628, 0.65, 4500, 450, 87},
    {{0, -0.316, 0}, {kHalf, kHalf, 0, 0}, -2.8973, 2.8973, 3.23, 3500, 350, 87},
    {{0.0825, 0, 0}, {kHalf, kHalf, 0, 0}, -3.0718, -0.0698, 3.59, 3500, 350, 87},
    {{-0.0825, 0.384, 0}, {kHalf, -kHalf, 0, 0}, -2.8973, 2.8973, 1.23, 2000, 200, 12},
    {{0, 0, 0}, {kHalf, kHalf, 0, 0}, -0.0175, 3.7525, 1.67, 2000, 200, 12},
    {{0.088, 0, 0}, {kHalf, kHalf, 0, 0}, -2.8973, 2.8973, 0.74, 2000, 200, 12},
};

void set3(double* d, const std::array<double, 3>& v) {
  for (int i = 0; i < 3; ++i) d[i] = v[i];
}

// A visual-only capsule from a to b (arm links do not collide; the hand and fingers do).
void visual_capsule(mjsBody* body, const std::array<double, 3>& a, const std::array<double, 3>& b,
                    double radius, const std::array<float, 4>& rgba, double mass) {
  mjsGeom* g = mjs_addGeom(body, nullptr);
  const double len = std::sqrt((b[0] - a[0]) * (b[0] - a[0]) + (b[1] - a[1]) * (b[1] - a[1]) +
                               (b[2] - a[2]) * (b[2] - a[2]));
  if (len < 1e-6) {
    g->type = mjGEOM_SPHERE;
    g->size[0] = radius;
    set3(g->pos, a);
  } else {
    g->type = mjGEOM_CAPSULE;
    g->size[0] = radius;
    for (int i = 0; i < 3; ++i) {
      g->fromto[i] = a[i];
      g->fromto[3 + i] = b[i];
    }
  }
  for (int i = 0; i < 4; ++i) g->rgba[i] = rgba[i];
  g->contype = 0;
  g->conaffinity = 0;
  g->mass = mass;
  g->group = 1;
}

mjsActuator* position_servo(mjSpec* spec, const std::string& name, const std::string& target,
                            mjtTrn transmission, double kp, double kv, double lower, double upper,
                            double max_force) {
  mjsActuator* a = mjs_addActuator(spec, nullptr);
  set_name(a->element, name);
  a->trntype = transmission;
  mjs_setString(a->target, target.c_str());
  double kv_arg[1] = {kv};
  const char* err = mjs_setToPosition(a, kp, kv_arg, nullptr, nullptr, 0);
  if (err != nullptr && *err != '\0') throw Error(fmt::format("panda arm: actuator {}: {}", name, err));
  a->ctrlrange[0] = lower;
  a->ctrlrange[1] = upper;
  a->ctrllimited = mjLIMITED_TRUE;
  a->forcerange[0] = -max_force;
  a->forcerange[1] = max_force;
  a->forcelimited = mjLIMITED_TRUE;
  return a;
}

}  // namespace

void add_panda_arm(SceneBuilder* scene, const PandaArmSpec& s) {
  mjSpec* spec = scene->spec();
  const std::string& p = s.prefix;
  mjsBody* base = mjs_addBody(scene->world(), nullptr);
  set_name(base->element, p + "link0");
  set3(base->pos, s.base_pos);
  const std::array<float, 4> dark = {0.25f, 0.25f, 0.28f, 1.0f};
  visual_capsule(base, {0, 0, 0.02}, {0, 0, 0.18}, 0.07, dark, 0.63);
  mjsBody* parent = base;
  for (int i = 0; i < 7; ++i) {
    const LinkGeometry& l = kLinks[i];
    mjsBody* link = mjs_addBody(parent, nullptr);
    set_name(link->element, fmt::format("{}link{}", p, i + 1));
    set3(link->pos, l.pos);
    for (int k = 0; k < 4; ++k) link->quat[k] = l.quat[k];
    link->gravcomp = 1;
    mjsJoint* j = mjs_addJoint(link, nullptr);
    set_name(j->element, fmt::format("{}joint{}", p, i + 1));
    j->type = mjJNT_HINGE;
    j->axis[0] = 0;
    j->axis[1] = 0;
    j->axis[2] = 1;
    j->range[0] = l.lower;
    j->range[1] = l.upper;
    j->limited = mjLIMITED_TRUE;
    j->armature = 0.1;
    j->damping[0] = 1.0;
    // The link's body: a capsule along the segment to the next joint (the next link's origin).
    const std::array<double, 3> next = i + 1 < 7 ? kLinks[i + 1].pos : std::array<double, 3>{0, 0, 0.107};
    const double r = i < 4 ? 0.06 : 0.045;
    visual_capsule(link, {0, 0, 0}, next, r, (i % 2 == 0) ? s.rgba : dark, l.mass);
    if (next[0] == 0 && next[1] == 0 && next[2] == 0)
      visual_capsule(link, {0, 0, -0.05}, {0, 0, 0.05}, r, s.rgba, 0.01);
    position_servo(spec, fmt::format("{}act{}", p, i + 1), fmt::format("{}joint{}", p, i + 1), mjTRN_JOINT,
                   l.kp, l.kv, l.lower, l.upper, l.max_force);
    parent = link;
  }
  // Hand: flange 0.107 m along link7's z, turned -45 degrees about z (the Panda's hand mount).
  mjsBody* hand = mjs_addBody(parent, nullptr);
  set_name(hand->element, p + "hand");
  hand->pos[2] = 0.107;
  const auto hq = quat_from_axis_angle({0, 0, 1}, -M_PI / 4);
  for (int k = 0; k < 4; ++k) hand->quat[k] = hq[k];
  hand->gravcomp = 1;
  mjsGeom* palm = mjs_addGeom(hand, nullptr);
  set_name(palm->element, p + "palm");
  palm->type = mjGEOM_BOX;
  palm->size[0] = 0.025;
  palm->size[1] = 0.095;
  palm->size[2] = 0.028;
  palm->pos[2] = 0.03;
  palm->mass = 0.73;
  for (int k = 0; k < 4; ++k) palm->rgba[k] = s.rgba[k];
  const double finger_z = 0.0584;
  for (int side = 0; side < 2; ++side) {
    const std::string which = side == 0 ? "left" : "right";
    const double sign = side == 0 ? 1.0 : -1.0;
    mjsBody* finger = mjs_addBody(hand, nullptr);
    set_name(finger->element, p + "finger_" + which + "_body");
    finger->pos[2] = finger_z;
    finger->gravcomp = 1;
    mjsJoint* j = mjs_addJoint(finger, nullptr);
    set_name(j->element, p + "finger_" + which);
    j->type = mjJNT_SLIDE;
    j->axis[0] = 0;  // mjs_addJoint starts with axis (0, 0, 1): set every component
    j->axis[1] = sign;
    j->axis[2] = 0;
    j->range[0] = 0;
    j->range[1] = kPandaFingerOpen;
    j->limited = mjLIMITED_TRUE;
    j->armature = 0.01;
    j->damping[0] = 2.0;
    mjsGeom* shell = mjs_addGeom(finger, nullptr);
    shell->type = mjGEOM_BOX;
    shell->size[0] = 0.011;
    shell->size[1] = 0.006;
    shell->size[2] = 0.024;
    shell->pos[1] = sign * 0.012;
    shell->pos[2] = 0.024;
    shell->mass = 0.015;
    for (int k = 0; k < 4; ++k) shell->rgba[k] = dark[k];
    shell->contype = 0;
    shell->conaffinity = 0;
    // The pad: the colliding inner face; faces meet at y = 0 when the fingers are closed.
    mjsGeom* pad = mjs_addGeom(finger, nullptr);
    set_name(pad->element, p + "pad_" + which);
    pad->type = mjGEOM_BOX;
    pad->size[0] = 0.0105;
    pad->size[1] = 0.003;
    pad->size[2] = 0.022;
    pad->pos[1] = sign * 0.003;
    pad->pos[2] = 0.024;
    pad->mass = 0.005;
    pad->friction[0] = 1.5;
    pad->friction[1] = 0.02;
    pad->friction[2] = 0.002;
    pad->condim = 4;
    pad->priority = 2;
    pad->solref[0] = 0.01;
    for (int k = 0; k < 4; ++k) pad->rgba[k] = 0.15f;
    pad->rgba[3] = 1.0f;
  }
  mjsSite* grip = mjs_addSite(hand, nullptr);
  set_name(grip->element, p + "grip");
  grip->pos[2] = finger_z + 0.026;
  grip->size[0] = 0.006;
  grip->rgba[3] = 0;
  // Wrist camera on the hand, looking past the fingers.
  mjsCamera* cam = mjs_addCamera(hand, nullptr);
  set_name(cam->element, p + "wrist");
  cam->pos[0] = 0.06;
  cam->pos[2] = 0.045;
  cam->alt.type = mjORIENTATION_XYAXES;
  const auto xy = look_at_xyaxes({0.06, 0, 0.045}, {0.0, 0, 0.16});
  for (int k = 0; k < 6; ++k) cam->alt.xyaxes[k] = xy[k];
  cam->fovy = 75;
  // Fingers move together (right = left) and one servo drives their mean opening.
  mjsEquality* eq = mjs_addEquality(spec, nullptr);
  eq->type = mjEQ_JOINT;
  eq->objtype = mjOBJ_JOINT;
  mjs_setString(eq->name1, (p + "finger_right").c_str());
  mjs_setString(eq->name2, (p + "finger_left").c_str());
  eq->data[0] = 0;
  eq->data[1] = 1;
  eq->solref[0] = 0.005;
  mjsTendon* tendon = mjs_addTendon(spec, nullptr);
  set_name(tendon->element, p + "fingers");
  mjs_wrapJoint(tendon, (p + "finger_left").c_str(), 0.5);
  mjs_wrapJoint(tendon, (p + "finger_right").c_str(), 0.5);
  position_servo(spec, p + "gripper", p + "fingers", mjTRN_TENDON, 800, 40, 0.0, kPandaFingerOpen, 40);
  // The hand's parts do not collide with each other or the last links.
  for (const char* a : {"link6", "link7", "hand"}) {
    for (const char* b : {"finger_left_body", "finger_right_body", "hand"}) {
      if (std::string(a) == b) continue;
      mjsExclude* ex = mjs_addExclude(spec);
      mjs_setString(ex->bodyname1, (p + a).c_str());
      mjs_setString(ex->bodyname2, (p + b).c_str());
    }
  }
  mjsExclude* ex = mjs_addExclude(spec);
  mjs_setString(ex->bodyname1, (p + "finger_left_body").c_str());
  mjs_setString(ex->bodyname2, (p + "finger_right_body").c_str());
}

}  // namespace fluxvla::sim
