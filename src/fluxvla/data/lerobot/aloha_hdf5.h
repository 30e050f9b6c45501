// ALOHA-style HDF5 episodes -> LeRobot dataset.
//
// An ALOHA episode file (act / aloha recording scripts) holds, per timestep t:
//   /observations/qpos [T, 14]   joint positions (left arm 6 + gripper, right arm 6 + gripper)
//   /observations/qvel [T, 14]   joint velocities (optional)
//   /action [T, 14]              commanded joint positions
//   /observations/images/<cam>   [T, H, W, 3] uint8 RGB, or JPEG-compressed rows [T, max_len] uint8
//                                (root attribute `compress` true; optional /compress_len [num_cams, T])
// The mapping (a YAML file read through the options machinery, or the defaults below) says
// which HDF5 datasets become which LeRobot features and records the embodiment conventions
// (camera names, arm order, joint names, gripper representation, fps) in info.json under
// "fluxvla". Every mismatch (missing dataset, row counts that differ from the state's, camera
// sizes that change between episodes) is a FormatError naming the episode file and the field.
#pragma once

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "fluxvla/data/lerobot/writer.h"

namespace fluxvla::data::lerobot {

struct AlohaHdf5Mapping {
  std::string state = "/observations/qpos";
  std::string action = "/action";
  std::optional<std::string> velocity = std::string("/observations/qvel");  // null: not converted
  std::optional<std::string> effort;
  std::optional<std::string> ee_pose;  // end-effector pose -> observation.ee_pose
  std::string images_group = "/observations/images";
  // LeRobot camera name (observation.images.<name>) -> HDF5 dataset. Empty: every member of
  // images_group under its own name.
  std::map<std::string, std::string> cameras;
  std::string task = "";  // the instruction of every frame; required
  double fps = 50;        // ALOHA records at 50 Hz
  std::string robot_type = "aloha";
  std::vector<std::string> joint_names = {"left_waist",         "left_shoulder",      "left_elbow",
                                          "left_forearm_roll",  "left_wrist_angle",   "left_wrist_rotate",
                                          "left_gripper",       "right_waist",        "right_shoulder",
                                          "right_elbow",        "right_forearm_roll", "right_wrist_angle",
                                          "right_wrist_rotate", "right_gripper"};
  std::string arm_order = "left,right";
  std::string gripper = "normalized_position";  // how gripper channels are represented

  template <class V>
  void visit(V& v) {
    v.field("state", &state, "HDF5 dataset of observation.state [T, D].");
    v.field("action", &action, "HDF5 dataset of action [T, D].");
    v.field("velocity", &velocity, "HDF5 dataset of observation.velocity, or null.");
    v.field("effort", &effort, "HDF5 dataset of observation.effort, or null.");
    v.field("ee_pose", &ee_pose, "HDF5 dataset of observation.ee_pose (end-effector pose), or null.");
    v.field("images_group", &images_group, "Group whose members are camera streams.");
    v.field("cameras", &cameras, "Camera name -> HDF5 dataset; empty: every member of images_group.");
    v.required("task", &task, "Language instruction of every frame.");
    v.field("fps", &fps, "Recording rate in frames per second.");
    v.field("robot_type", &robot_type, "Robot type recorded in info.json.");
    v.field("joint_names", &joint_names, "Names of the state / action dimensions, in order.");
    v.field("arm_order", &arm_order, "Order of the arms in the state / action vectors.");
    v.field("gripper", &gripper, "Representation of the gripper channels.");
  }
  void validate() const;
};

// Loads a mapping YAML file (unknown keys are errors naming the key); missing keys keep defaults.
AlohaHdf5Mapping load_aloha_mapping(const std::filesystem::path& yaml);

// Converts `episodes` (in the given order) into a new dataset at `out`.
void convert_aloha_hdf5(const std::vector<std::filesystem::path>& episodes, const std::filesystem::path& out,
                        const AlohaHdf5Mapping& mapping, LeRobotWriterOptions writer_options = {});

}  // namespace fluxvla::data::lerobot
