// Scripted-expert data generation into a LeRobot dataset (`fluxvla datagen sim CONFIG`).
//
// CONFIG's `datagen:` section (DatagenOptions) names task configs; for each task the expert is
// run on demonstration seeds seed, seed + 1, ... and the first `episodes` successful ones are
// kept, in seed order (failures are counted and reported with their seeds, never written).
// Frames: one per control step (fps = the task's control_hz): the observation the policy saw
// (cameras, state, joint state, privileged object poses), the action taken, next.reward (staged)
// and next.success; the episode ends at the first step whose next.success holds.
//
// Workers (`workers: N`): N forked processes split each batch of seeds (seed i goes to worker
// i mod N); each simulates, renders and encodes its successful episodes' videos (one encoder
// thread each) into <out>.parts/, and the parent then writes the dataset in seed order with
// LeRobotDatasetWriter::save_episode_with_videos (stream copy, no re-encoding). The dataset is
// therefore byte-identical for any N (tested), and a run that fails leaves no dataset: it is
// written to <out>.partial and renamed at the end. A progress line with an ETA goes to stderr.
// Seeds at or above kEvalSeedBase are reserved for evaluation initial states and refused.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "fluxvla/core/options.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/core/sample.h"
#include "fluxvla/sim/env.h"

namespace fluxvla::sim {

// Evaluation initial states are seeds kEvalSeedBase + i; demonstrations use seeds below it.
inline constexpr uint64_t kEvalSeedBase = 1000000;

struct DatagenOptions {
  std::vector<std::string> tasks;  // task config files (relative paths: to the config's folder, then the cwd)
  int64_t episodes = 50;           // successful episodes per task
  int64_t workers = 1;
  std::string out;
  std::string format = "v3.0";
  int64_t image_width = 224;
  int64_t image_height = 224;
  std::optional<std::vector<std::string>> cameras;  // null: each task's cameras
  uint64_t seed = 0;
  double max_attempts_factor = 3.0;  // give up on a task after episodes * factor seeds
  bool randomize_colors = false;
  double light_jitter = 0.0;
  double camera_jitter = 0.0;
  double mass_jitter = 0.0;
  double friction_jitter = 0.0;
  double waypoint_noise = 0.0;
  double action_noise = 0.0;
  std::string codec = "av1";  // av1 (LeRobot's default) | h264
  int64_t crf = 30;
  std::optional<std::string> preset;  // null: the encoder's default (SVT-AV1 1.4: 10; x264: medium)
  bool progress = true;

  template <class V>
  void visit(V& v) {
    v.required("tasks", &tasks, "Task config files (configs/sim/tasks/*.yaml); one dataset holds them all.");
    v.field("episodes", &episodes, "Successful episodes kept per task.");
    v.field("workers", &workers, "Worker processes (the dataset is identical for any number).");
    v.required("out", &out, "Dataset root to create (must not exist).");
    v.field("format", &format, "LeRobot format: v3.0 | v2.1.");
    v.field("image_width", &image_width, "Camera frame width (pixels).");
    v.field("image_height", &image_height, "Camera frame height (pixels).");
    v.field("cameras", &cameras, "Cameras to record (null: each task's; []: none, state-only).");
    v.field("seed", &seed, "First demonstration seed (seeds >= 1000000 are evaluation states).");
    v.field("max_attempts_factor", &max_attempts_factor, "Seeds tried per task at most: episodes x this.");
    v.field("randomize_colors", &randomize_colors, "Draw object colours from their palettes.");
    v.field("light_jitter", &light_jitter, "Relative light intensity jitter (0.2 = +-20%).");
    v.field("camera_jitter", &camera_jitter, "Camera position jitter (m).");
    v.field("mass_jitter", &mass_jitter,
            "Relative object mass jitter (0.2 = +-20%; inertia scales with it).");
    v.field("friction_jitter", &friction_jitter, "Relative object sliding-friction jitter.");
    v.field("waypoint_noise", &waypoint_noise, "Expert waypoint noise std (m).");
    v.field("action_noise", &action_noise, "Expert action noise std (normalized units).");
    v.field("codec", &codec, "Video codec: av1 | h264.");
    v.field("crf", &crf, "Video constant rate factor.");
    v.field("preset", &preset,
            "Encoder speed preset (null: the encoder's default). av1: SVT-AV1 0-13, higher is faster "
            "(12 encodes ~2.4x faster than the default 10 at larger files); h264: ultrafast ... veryslow.");
    v.field("progress", &progress, "A progress line with ETA on stderr.");
  }
  void validate() const;
};

struct TaskDatagenReport {
  std::string task;
  int64_t attempts = 0;
  int64_t successes = 0;
  std::vector<uint64_t> failed_seeds;
  std::vector<uint64_t> kept_seeds;
  int64_t frames = 0;
};

struct DatagenReport {
  std::vector<TaskDatagenReport> tasks;
  int64_t frames = 0;
  int64_t episodes = 0;
  double seconds = 0;
  int64_t workers = 1;
  std::string to_json() const;
};

// One expert rollout (also used by `fluxvla sim record` and the benchmark).
struct EpisodeRecording {
  std::vector<Sample> frames;        // per step: state, joint state, poses, action, next.*, task
  std::vector<std::string> cameras;  // observation camera names
  std::vector<Array> videos;         // per camera: uint8 [T, H, W, 3]
  bool success = false;
  int64_t steps = 0;
  std::string failure;  // why it failed ("expert gave up in ...", "horizon")
};
// Runs env's expert from reset(seed) until success, the horizon or the expert giving up.
// `object_slots`: the privileged pose vector is padded with zeros to 7 * object_slots values.
EpisodeRecording record_episode(Env* env, uint64_t seed, const ExpertOptions& expert, int64_t object_slots);

// Builds the tasks of `options` (config files resolved against `config_dir`), runs the workers
// and writes the dataset. Throws ConfigError / Error naming the task, seed or worker.
DatagenReport run_datagen(const Registry& registry, const DatagenOptions& options,
                          const std::filesystem::path& config_dir);

// Loads a task config (a `{type: TabletopTask, ...}` file or a file whose `task:` key holds one).
std::unique_ptr<Task> load_task(const Registry& registry, const std::filesystem::path& path);

// The folders shipped task names are looked up in, in order: ./configs/sim/tasks, then the first
// configs/sim/tasks above the running binary.
std::vector<std::filesystem::path> shipped_task_dirs();
// A task given as a config file (tried under `base_dir` first when it is set, then as given) or
// as a name looked up as <dir>/<name>.yaml in `dirs`. Throws ConfigError naming the task, with a
// did-you-mean and the names found.
std::filesystem::path resolve_task_config(const std::string& task,
                                          const std::vector<std::filesystem::path>& dirs,
                                          const std::filesystem::path& base_dir = {});

}  // namespace fluxvla::sim
