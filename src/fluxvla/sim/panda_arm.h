// An in-house 7-DoF arm with a parallel gripper, built from primitives with mjSpec: the Franka
// Emika Panda's published kinematics (link offsets d1 = 0.333, d3 = 0.316, a4 = 0.0825,
// d5 = 0.384, a7 = 0.088, flange 0.107 m; joint ranges of the datasheet), capsule links, position
// servos per joint and gravity compensation on every link, a two-finger gripper coupled by an
// equality constraint and driven by one position servo on a tendon.
//
// Names (with `prefix`, default "robot/"): joints <p>joint1..7, finger joints <p>finger_left /
// <p>finger_right (0 = closed, 0.04 m = open), actuators <p>act1..7 (joint targets, rad) and
// <p>gripper (finger opening target, m), sites <p>grip (between the fingertips: the end-effector
// point the controllers move) and <p>wrist_cam_site, the wrist camera <p>wrist (looks along the
// fingers), finger pad geoms <p>pad_left / <p>pad_right, link bodies <p>link0..7 and <p>hand.
//
// This stands in for the published Panda MJCF (robosuite / MuJoCo Menagerie), which is not
// available as a pinned package here; a real model loaded from files plugs into the same
// ArmInterface (arm_interface.h) by its names.
#pragma once

#include <array>
#include <string>

#include "fluxvla/sim/scene.h"

namespace fluxvla::sim {

struct PandaArmSpec {
  std::string prefix = "robot/";
  std::array<double, 3> base_pos = {-0.56, 0.0, 0.0};  // on the table, facing +x
  // "home": gripper above the table centre pointing down.
  std::array<double, 7> home = {0.0, -0.35, 0.0, -2.45, 0.0, 2.1, 0.785};
  std::array<float, 4> rgba = {0.92f, 0.92f, 0.95f, 1.0f};
};

inline constexpr double kPandaFingerOpen = 0.04;  // each finger's travel (m)

// Adds the arm to `scene` (bodies under the world, actuators, tendon, equality, wrist camera).
void add_panda_arm(SceneBuilder* scene, const PandaArmSpec& spec);

}  // namespace fluxvla::sim
