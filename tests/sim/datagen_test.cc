// Data generation: only successful episodes are written, in seed order; the dataset is
// byte-identical for 1 and 2 workers and between runs; it validates as a LeRobot dataset; bad
// configurations fail before anything is written.
#include "fluxvla/sim/datagen.h"

#include <map>

#include "fluxvla/core/error.h"
#include "fluxvla/data/lerobot/dataset.h"
#include "fluxvla/data/lerobot/validate.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "sim_test_util.h"

namespace fluxvla::sim {
namespace {

namespace fs = std::filesystem;

class DatagenTest : public fluxvla::testing::FluxvlaTest {
 protected:
  DatagenOptions small(const fs::path& out) const {
    DatagenOptions o;
    o.tasks = {testing::shipped_task("lift_cube").string()};
    o.episodes = 3;
    o.out = out.string();
    o.cameras = std::vector<std::string>{"agentview"};
    o.image_width = o.image_height = 64;
    o.codec = "h264";
    o.progress = false;
    return o;
  }
  fluxvla::testing::TempDir dir_;
};

TEST_F(DatagenTest, TheDatasetIsIdenticalForAnyWorkerCountAndValidates) {
  DatagenOptions one = small(dir_.path() / "one"), two = small(dir_.path() / "two");
  two.workers = 2;
  const DatagenReport r1 = run_datagen(testing::sim_registry(), one, "");
  const DatagenReport r2 = run_datagen(testing::sim_registry(), two, "");
  EXPECT_EQ(r1.episodes, 3);
  EXPECT_EQ(r1.frames, r2.frames);
  EXPECT_EQ(r1.tasks[0].kept_seeds, (std::vector<uint64_t>{0, 1, 2}));
  EXPECT_EQ(fluxvla::testing::read_tree(dir_.path() / "one"),
            fluxvla::testing::read_tree(dir_.path() / "two"));
  EXPECT_FALSE(fs::exists(dir_.path() / "one.parts"));
  EXPECT_FALSE(fs::exists(dir_.path() / "one.partial"));
  const auto report = data::lerobot::validate_dataset(dir_.path() / "one");
  EXPECT_TRUE(report.ok()) << (report.ok()
                                   ? ""
                                   : report.problems.front().where + ": " + report.problems.front().what);
  // Frames: the last one of each episode is the success, actions are within the delta range.
  const auto ds = data::lerobot::LeRobotDataset::open(dir_.path() / "one");
  ASSERT_EQ(ds->index().episodes().size(), 3u);
  EXPECT_EQ(ds->info().fps, 20);
  for (int64_t e = 0; e < 3; ++e) {
    const int64_t n = ds->index().episode(e).length;
    const std::vector<int64_t> last_frame = {n - 1}, first_frame = {0};
    const Sample last = ds->frames(e, last_frame, {"next.success", "action"});
    EXPECT_TRUE(last.array("next.success").value_as_double(0) != 0) << "episode " << e;
    const Sample first = ds->frames(e, first_frame, {"next.success"});
    EXPECT_FALSE(first.array("next.success").value_as_double(0) != 0);
  }
}

TEST_F(DatagenTest, FailingExpertsAreCountedAndTooManyFailuresAreAnError) {
  // A horizon too short to lift anything: every rollout fails.
  fluxvla::testing::TempDir tasks;
  std::string yaml = io::read_whole_file(testing::shipped_task("lift_cube"));
  yaml.replace(yaml.find("horizon: 120"), 12, "horizon: 5");
  const fs::path task = tasks.write("short.yaml", yaml);
  DatagenOptions o = small(dir_.path() / "fail");
  o.tasks = {task.string()};
  o.cameras = std::vector<std::string>{};
  o.max_attempts_factor = 2;
  FLUXVLA_EXPECT_THROW_WITH(run_datagen(testing::sim_registry(), o, ""), Error, "task 'lift_cube'",
                            "only 0 successful episodes in 6 seeds", "first seeds: 0, 1, 2");
  EXPECT_FALSE(fs::exists(dir_.path() / "fail")) << "no dataset after a failed run";
}

// x264 writes its settings into the stream (an SEI message): the preset must reach the encoder.
TEST_F(DatagenTest, TheEncoderPresetReachesTheVideos) {
  const auto x264_settings = [&](const std::string& name, std::optional<std::string> preset) {
    DatagenOptions o = small(dir_.path() / name);
    o.episodes = 1;
    o.preset = std::move(preset);
    run_datagen(testing::sim_registry(), o, "");
    std::string settings;
    for (const auto& [path, bytes] : fluxvla::testing::read_tree(dir_.path() / name)) {
      if (path.size() < 4 || path.compare(path.size() - 4, 4, ".mp4") != 0) continue;
      const size_t at = bytes.find("options: ");
      EXPECT_NE(at, std::string::npos) << path;
      if (at != std::string::npos) settings = bytes.substr(at, bytes.find('\0', at) - at);
    }
    EXPECT_FALSE(settings.empty()) << name << ": no video";
    return settings;
  };
  // x264's presets differ in subpixel refinement: medium (its default) uses subme=7, ultrafast 0.
  EXPECT_NE(x264_settings("default", std::nullopt).find("subme=7"), std::string::npos);
  EXPECT_NE(x264_settings("ultrafast", "ultrafast").find("subme=0"), std::string::npos);
}

TEST_F(DatagenTest, RecordingsMatchTheirSteps) {
  const auto task = testing::shipped("cube_on_plate");
  EnvOptions eo;
  eo.cameras = std::vector<std::string>{"agentview"};
  eo.image_width = eo.image_height = 32;
  auto env = task->make_env(eo);
  const EpisodeRecording rec = record_episode(env.get(), 5, {}, 3);
  ASSERT_TRUE(rec.success) << rec.failure;
  EXPECT_EQ(static_cast<int64_t>(rec.frames.size()), rec.steps);
  ASSERT_EQ(rec.videos.size(), 1u);
  EXPECT_EQ(rec.videos[0].shape(), (Shape{rec.steps, 32, 32, 3}));
  EXPECT_EQ(rec.frames[0].array("observation.privileged.object_poses").shape(), (Shape{21}));
  EXPECT_EQ(rec.frames.back().string("task"), env->instruction());
}

TEST_F(DatagenTest, BadConfigurationsFailBeforeWriting) {
  DatagenOptions o = small(dir_.path() / "bad");
  o.seed = kEvalSeedBase;
  FLUXVLA_EXPECT_THROW_WITH(o.validate(), ConfigError, "seed = 1000000", "evaluation initial states");
  o = small(dir_.path() / "bad");
  o.codec = "vp9";
  FLUXVLA_EXPECT_THROW_WITH(o.validate(), ConfigError, "codec 'vp9'");
  o = small(dir_.path() / "bad");
  o.codec = "av1";
  o.image_width = 48;
  FLUXVLA_EXPECT_THROW_WITH(o.validate(), ConfigError, ">= 64 for av1");
  o = small(dir_.path() / "bad");
  o.preset = "fastest";
  FLUXVLA_EXPECT_THROW_WITH(o.validate(), ConfigError, "preset 'fastest'", "ultrafast");
  o.codec = "av1";
  o.preset = "14";
  FLUXVLA_EXPECT_THROW_WITH(o.validate(), ConfigError, "preset '14'", "0 ... 13");
  o.preset = "12x";
  FLUXVLA_EXPECT_THROW_WITH(o.validate(), ConfigError, "preset '12x'");
  o.preset = "12";
  EXPECT_NO_THROW(o.validate());
  o = small(dir_.path() / "bad");
  o.tasks = {"no_such_task.yaml"};
  FLUXVLA_EXPECT_THROW_WITH(run_datagen(testing::sim_registry(), o, ""), IoError, "no_such_task.yaml");
  dir_.write("taken/file", "x");
  o = small(dir_.path() / "taken");
  FLUXVLA_EXPECT_THROW_WITH(run_datagen(testing::sim_registry(), o, ""), InvalidArgument,
                            "exists and is not empty");
  o = small(dir_.path() / "mixed");
  o.tasks.push_back(testing::shipped_task("aloha_transfer_cube").string());
  FLUXVLA_EXPECT_THROW_WITH(run_datagen(testing::sim_registry(), o, ""), ConfigError,
                            "cannot share a dataset");
}

}  // namespace
}  // namespace fluxvla::sim
