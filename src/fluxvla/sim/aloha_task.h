// AlohaTask (registered Task "AlohaTask"): gym-aloha's bimanual ViperX scenes — a published
// scene no one here wrote (gym-aloha 0.1.5 on PyPI, fetched pinned by scripts/bootstrap) —
// loaded through MuJoCo's MJCF parser into an mjSpec, extended with a pinch site per gripper,
// and driven with ALOHA's conventions:
//   action (14):  [left waist, shoulder, elbow, forearm_roll, wrist_angle, wrist_rotate (rad,
//                 absolute), left gripper (0 closed .. 1 open, gym-aloha's normalized puppet
//                 finger position), the same 7 for the right arm]
//   observation.state (14): the same layout, measured (normalized finger positions)
//   observation.joint_state (16): raw joint positions (fingers in m)
//   50 Hz control (gym-aloha's DT = 0.02 s: 10 physics steps of 2 ms)
// Scenes:
//   transfer_cube  the right arm picks the red cube, hands it to the left arm; success: the left
//                  fingers touch the cube and the cube does not touch the table (gym-aloha's
//                  reward 4); staged reward 0..4 as gym-aloha's, divided by 4.
//   insertion      the right arm picks the red peg, the left the blue socket; success: the peg
//                  touches the pin inside the socket (reward 4).
// Initial states follow gym-aloha's sample_box_pose / sample_insertion_pose ranges (cube x in
// [0, 0.2], y in [0.4, 0.6]; peg x [0.1, 0.2], socket x [-0.2, -0.1]) drawn with our Rng.
// The scripted expert plans pinch-site waypoints from the privileged object poses and tracks
// them with one PoseIk per arm (aloha_task.cc).
// Assets: `assets` in the config, else FLUXVLA_GYM_ALOHA_ASSETS, else build/_deps/gym_aloha-0.1.5/
// assets found above the working directory or the running binary.
#pragma once

#include <string>
#include <vector>

#include "fluxvla/core/options.h"
#include "fluxvla/sim/env.h"

namespace fluxvla::sim {

enum class AlohaScene { kTransferCube, kInsertion };

}  // namespace fluxvla::sim

namespace fluxvla {
template <>
struct EnumTraits<sim::AlohaScene> {
  static std::vector<std::pair<sim::AlohaScene, std::string_view>> names() {
    return {{sim::AlohaScene::kTransferCube, "transfer_cube"}, {sim::AlohaScene::kInsertion, "insertion"}};
  }
};
}  // namespace fluxvla

namespace fluxvla::sim {

struct AlohaTaskOptions {
  std::string name;
  std::string suite = "bimanual";
  std::string description;
  AlohaScene scene = AlohaScene::kTransferCube;
  std::string assets;  // empty: located as described above
  std::vector<std::string> instructions;
  int64_t horizon = 400;
  std::vector<std::string> cameras = {"top"};

  template <class V>
  void visit(V& v) {
    v.required("name", &name, "Task name.");
    v.field("suite", &suite, "Suite.");
    v.field("description", &description, "One line for `fluxvla sim list`.");
    v.field("scene", &scene, "transfer_cube | insertion (gym-aloha's bimanual_viperx_<scene>.xml).");
    v.field("assets", &assets, "gym-aloha assets folder (empty: FLUXVLA_GYM_ALOHA_ASSETS or build/_deps).");
    v.required("instructions", &instructions, "Language instructions (one per episode, seeded).");
    v.field("horizon", &horizon, "Control steps (50 Hz) before an episode fails.");
    v.field("cameras", &cameras,
            "Rendered cameras of the scene: top, angle, front_close, left_pillar, right_pillar, left_wrist, "
            "right_wrist.");
  }
  void validate() const;
};

class AlohaTask final : public Task {
 public:
  using Options = AlohaTaskOptions;
  explicit AlohaTask(Options options);
  const TaskInfo& info() const override { return info_; }
  std::unique_ptr<Env> make_env(const EnvOptions& options) const override;
  std::string scene_mjcf() const override { return mjcf_; }
  std::string scene_mjcf_at(uint64_t seed) const override;
  const Options& options() const { return options_; }

 private:
  Options options_;
  TaskInfo info_;
  ModelPtr model_;
  std::string mjcf_;
};

// The gym-aloha assets folder for `configured` (see the file comment); throws IoError listing
// where it looked.
std::string find_gym_aloha_assets(const std::string& configured);

}  // namespace fluxvla::sim
