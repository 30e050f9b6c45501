// `fluxvla datagen synthetic OUT`: a procedural LeRobot dataset for demos, tests and benchmarks
// (docs/train.md). Each episode is a 6-joint reaching motion toward one of two targets; the task
// string names the target ("reach the red target" / "reach the blue target"), the 64x64 camera
// renders both targets and the end effector, so state, image and language all carry signal.
//   joint j at step t: q_j(t) = c_j + a_j (1 - cos(pi t / (T - 1))) / 2 + small episode noise,
//   with the end point c + a depending on the target; action(t) = q(t + 1) (position targets;
//   the last action repeats q(T - 1)).
#include <cmath>
#include <cstdio>

#include <fmt/format.h>

#include "commands.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/rng.h"
#include "fluxvla/data/lerobot/writer.h"

namespace fluxvla::app {

namespace {

constexpr int kJoints = 6;
constexpr int kImage = 64;

void draw_disk(Array& img, double cx, double cy, double r, const uint8_t rgb[3]) {
  auto px = img.mutable_span<uint8_t>();
  for (int y = 0; y < kImage; ++y) {
    for (int x = 0; x < kImage; ++x) {
      if ((x - cx) * (x - cx) + (y - cy) * (y - cy) <= r * r) {
        for (int c = 0; c < 3; ++c) px[(y * kImage + x) * 3 + c] = rgb[c];
      }
    }
  }
}

void write_synthetic(const std::string& out, int episodes, int length, double fps, uint64_t seed,
                     data::lerobot::FormatVersion version) {
  using data::lerobot::FeatureSpec;
  std::vector<FeatureSpec> features(3);
  features[0].key = "observation.state";
  features[0].dtype = "float32";
  features[0].shape = {kJoints};
  for (int j = 0; j < kJoints; ++j) features[0].names.push_back(fmt::format("joint{}", j));
  features[1] = features[0];
  features[1].key = "action";
  features[2].key = "observation.images.top";
  features[2].dtype = "video";
  features[2].shape = {kImage, kImage, 3};
  data::lerobot::LeRobotWriterOptions options;
  options.version = version;
  options.fps = fps;
  options.robot_type = "synthetic_reach";
  options.video.codec = io::VideoCodec::kH264;  // SVT-AV1 rejects frames below 64x64 margins; x264 is fast
  auto writer = data::lerobot::LeRobotDatasetWriter::create(out, features, options);
  const uint8_t red[3] = {220, 40, 40}, blue[3] = {40, 60, 220}, white[3] = {250, 250, 250};
  for (int e = 0; e < episodes; ++e) {
    Rng rng = Rng(seed).fork(static_cast<uint64_t>(e));
    const bool to_red = (e % 2) == 0;
    double start[kJoints], delta[kJoints];
    for (int j = 0; j < kJoints; ++j) {
      start[j] = rng.uniform(-0.3, 0.3);
      delta[j] = (to_red ? 0.8 : -0.8) * (1.0 - 0.1 * j) + rng.uniform(-0.1, 0.1);
    }
    const double red_x = 14 + rng.uniform(-3, 3), blue_x = 50 + rng.uniform(-3, 3),
                 target_y = 16 + rng.uniform(-3, 3);
    auto q = [&](int t, int j) {
      const double s = 0.5 * (1.0 - std::cos(M_PI * std::min(t, length - 1) / (length - 1)));
      return start[j] + delta[j] * s;
    };
    for (int t = 0; t < length; ++t) {
      std::vector<float> state(kJoints), action(kJoints);
      for (int j = 0; j < kJoints; ++j) {
        state[j] = static_cast<float>(q(t, j));
        action[j] = static_cast<float>(q(t + 1, j));
      }
      Array img = Array::zeros(DType::kUInt8, {kImage, kImage, 3});
      std::memset(img.raw_mutable(), 96, img.nbytes());
      draw_disk(img, red_x, target_y, 5, red);
      draw_disk(img, blue_x, target_y, 5, blue);
      // End effector: joint 0 moves it sideways, joint 1 up; it travels toward the target.
      draw_disk(img, 32 + 22 * state[0], 52 - 20 * std::abs(state[1]), 3, white);
      Sample s;
      s.set("observation.state", Array::from_vector(state, {kJoints}));
      s.set("action", Array::from_vector(action, {kJoints}));
      s.set("observation.images.top", img);
      s.set("task", std::string(to_red ? "reach the red target" : "reach the blue target"));
      writer->add_frame(s);
    }
    writer->save_episode();
  }
}

}  // namespace

void add_datagen_command(CLI::App* app) {
  auto* datagen = app->add_subcommand("datagen", "Generate datasets.");
  datagen->require_subcommand(1);
  struct Args {
    std::string out;
    int episodes = 12, length = 40;
    double fps = 10;
    uint64_t seed = 0;
    std::string version = "v3.0";
  };
  auto a = std::make_shared<Args>();
  auto* syn = datagen->add_subcommand(
      "synthetic",
      "Write a procedural LeRobot dataset: 6-joint reaching toward a red or blue target named by the task,\n"
      "a rendered 64x64 camera (H.264), action(t) = state(t + 1). Even episodes reach red, odd ones blue.");
  syn->add_option("out", a->out, "Dataset root (must not exist or be empty)")->required();
  syn->add_option("--episodes", a->episodes, "Episodes")->capture_default_str()->check(CLI::Range(1, 100000));
  syn->add_option("--length", a->length, "Frames per episode")
      ->capture_default_str()
      ->check(CLI::Range(2, 100000));
  syn->add_option("--fps", a->fps, "Frames per second")->capture_default_str();
  syn->add_option("--seed", a->seed, "Seed of the per-episode variation")->capture_default_str();
  syn->add_option("--format", a->version, "v3.0 | v2.1")
      ->capture_default_str()
      ->check(CLI::IsMember({"v3.0", "v2.1"}));
  add_datagen_sim_command(datagen);
  syn->callback([a] {
    write_synthetic(
        a->out, a->episodes, a->length, a->fps, a->seed,
        a->version == "v2.1" ? data::lerobot::FormatVersion::kV21 : data::lerobot::FormatVersion::kV30);
    std::printf("wrote %s: %d episodes x %d frames at %g fps\n", a->out.c_str(), a->episodes, a->length,
                a->fps);
  });
}

}  // namespace fluxvla::app
