// The sample pipeline on real LeRobot datasets written by our writer: sources and windows,
// statistics, transforms built from YAML through the registry, the loader (determinism across
// thread counts, resume) and the online adapter (live == offline).
#include <cmath>
#include <map>
#include <set>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/error.h"
#include "fluxvla/data/data.h"
#include "fluxvla/data/lerobot/writer.h"
#include "fluxvla/data/pipeline/data_config.h"
#include "test_support.h"

namespace fluxvla::data {
namespace {

using lerobot::FeatureSpec;

constexpr int64_t kDim = 3;

float state_value(int64_t episode, int64_t frame, int64_t d) {
  return static_cast<float>(episode * 100 + frame) + static_cast<float>(d) / 10.0f;
}
float action_value(int64_t episode, int64_t frame, int64_t d) {
  return 1000.0f + state_value(episode, frame, d);
}

// Episodes of the given lengths; state / action encode (episode, frame); one 32x48 camera whose
// frame brightness encodes the frame index.
void write_dataset(const std::filesystem::path& root, const std::vector<int64_t>& lengths,
                   const std::string& task_prefix, bool camera = true, double fps = 10) {
  std::vector<FeatureSpec> features(2);
  features[0].key = "observation.state";
  features[0].dtype = "float32";
  features[0].shape = {kDim};
  features[1] = features[0];
  features[1].key = "action";
  if (camera) {
    FeatureSpec cam;
    cam.key = "observation.images.top";
    cam.dtype = "video";
    cam.shape = {32, 48, 3};
    features.push_back(cam);
  }
  lerobot::LeRobotWriterOptions options;
  options.fps = fps;
  auto writer = lerobot::LeRobotDatasetWriter::create(root, features, options);
  for (size_t e = 0; e < lengths.size(); ++e) {
    for (int64_t f = 0; f < lengths[e]; ++f) {
      Sample s;
      std::vector<float> state(kDim), action(kDim);
      for (int64_t d = 0; d < kDim; ++d) {
        state[d] = state_value(static_cast<int64_t>(e), f, d);
        action[d] = action_value(static_cast<int64_t>(e), f, d);
      }
      s.set("observation.state", Array::from_vector(state, {kDim}));
      s.set("action", Array::from_vector(action, {kDim}));
      if (camera) {
        Array img = Array::zeros(DType::kUInt8, {32, 48, 3});
        auto px = img.mutable_span<uint8_t>();
        for (size_t i = 0; i < px.size(); ++i) px[i] = static_cast<uint8_t>(20 + 20 * (f % 10));
        s.set("observation.images.top", img);
      }
      s.set("task", task_prefix + std::to_string(e % 2));
      writer->add_frame(s);
    }
    writer->save_episode();
  }
}

class PipelineDatasetTest : public testing::FluxvlaTest {
 protected:
  void SetUp() override {
    FluxvlaTest::SetUp();
    register_data(registry_);
  }
  static void SetUpTestSuite() {
    dir_ = new testing::TempDir();
    write_dataset(dir_->path() / "a", {5, 8, 6}, "pick cube ");
    write_dataset(dir_->path() / "b", {4, 4}, "open drawer ", /*camera=*/false);
    write_dataset(dir_->path() / "c", {3}, "open drawer ", /*camera=*/false, /*fps=*/20);
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static std::string root(const char* name) { return (dir_->path() / name).string(); }

  DataPipeline pipeline(const std::string& yaml) {
    return build_data_pipeline(registry_, parse_yaml(yaml, "test.yaml"), "data");
  }
  std::string source_yaml(const std::string& extra = "") const {
    return "dataset:\n  type: LeRobotDataset\n  root: " + root("a") +
           "\n  delta_timestamps: {observation.state: [-0.1, 0.0], observation.images.top: [0.0]}\n"
           "  action_horizon: 4\n" +
           extra;
  }

  Registry registry_;
  static testing::TempDir* dir_;
};
testing::TempDir* PipelineDatasetTest::dir_ = nullptr;

const char* kCollator =
    "collator: {type: DictCollator, stack: ['observation.*', 'action*', episode_index, frame_index, index, "
    "timestamp]}\n";

TEST_F(PipelineDatasetTest, SourceWindowsStayInsideTheEpisodeAndMarkPadding) {
  const DataPipeline p = pipeline(source_yaml() + kCollator);
  ASSERT_EQ(p.source->size(), 19);
  // Sample 5 is episode 1 frame 0: the state history pads backwards, never reading episode 0.
  Sample s = p.source->get({5, 0, 0});
  EXPECT_EQ(s.array("episode_index").value_as_double(0), 1);
  const Array& state = s.array("observation.state");
  ASSERT_EQ(state.shape(), (Shape{2, kDim}));
  EXPECT_EQ(state.at<float>({0, 0}), state_value(1, 0, 0));
  EXPECT_EQ(state.at<float>({1, 2}), state_value(1, 0, 2));
  EXPECT_EQ(s.array("observation.state_is_pad").at<bool>({0}), true);
  EXPECT_EQ(s.array("observation.state_is_pad").at<bool>({1}), false);
  EXPECT_EQ(s.array("observation.images.top").shape(), (Shape{1, 32, 48, 3}));
  EXPECT_EQ(s.string("source"), "default");
  EXPECT_EQ(s.string("task"), "pick cube 1");
  // Sample 11 is episode 1 frame 6 of 8: actions 6, 7, then two padded copies of frame 7.
  s = p.source->get({11, 0, 0});
  const Array& action = s.array("action");
  ASSERT_EQ(action.shape(), (Shape{4, kDim}));
  EXPECT_EQ(action.at<float>({0, 0}), action_value(1, 6, 0));
  EXPECT_EQ(action.at<float>({1, 0}), action_value(1, 7, 0));
  EXPECT_EQ(action.at<float>({3, 1}), action_value(1, 7, 1));
  EXPECT_EQ(s.array("action_is_pad").span<bool>()[1], false);
  EXPECT_EQ(s.array("action_is_pad").span<bool>()[2], true);
  // Video frames come from the right time: brightness 20 + 20 * (frame % 10) within the codec's error.
  EXPECT_NEAR(s.array("observation.images.top").at<uint8_t>({0, 16, 24, 0}), 20 + 20 * 6, 6);
}

TEST_F(PipelineDatasetTest, AnchorOffsetShiftsTheActionChunk) {
  const DataPipeline p = pipeline(source_yaml("  action_anchor_offset: 1\n") + kCollator);
  const Sample s = p.source->get({0, 0, 0});
  EXPECT_EQ(s.array("action").at<float>({0, 0}), action_value(0, 1, 0));
}

TEST_F(PipelineDatasetTest, ComputedStatisticsAreExactOverTheSelectedEpisodes) {
  const DataPipeline p =
      pipeline(source_yaml("  episodes: [0, 2]\n") + "stats_source: compute\n" + kCollator);
  EXPECT_EQ(p.source->size(), 11);
  const KeyStats& s = p.stats->get("default", "observation.state");
  std::vector<double> v;
  for (int64_t f = 0; f < 5; ++f) v.push_back(state_value(0, f, 1));
  for (int64_t f = 0; f < 6; ++f) v.push_back(state_value(2, f, 1));
  double mean = 0;
  for (double x : v) mean += x / static_cast<double>(v.size());
  EXPECT_EQ(s.count, 11);
  EXPECT_NEAR(s.mean[1], mean, 1e-4);
  EXPECT_NEAR(s.min[1], 0.1, 1e-6);
  EXPECT_NEAR(s.max[1], 205.1, 1e-4);
  EXPECT_TRUE(p.stats->has("default", "action"));
  // Metadata statistics cover all episodes: a subset is refused rather than silently wrong.
  FLUXVLA_EXPECT_THROW_WITH(pipeline(source_yaml("  episodes: [0, 2]\n") + kCollator), ConfigError,
                            "stats_source: metadata", "subset");
}

// Quantiles differ: stored ones are LeRobot's count-weighted mean of per-episode quantiles.
TEST_F(PipelineDatasetTest, MetadataStatisticsEqualComputedOnesForTheWholeDataset) {
  const DataPipeline meta = pipeline(source_yaml() + kCollator);
  const DataPipeline computed = pipeline(source_yaml() + "stats_source: compute\n" + kCollator);
  for (const char* key : {"observation.state", "action"}) {
    const KeyStats& a = meta.stats->get("default", key);
    const KeyStats& b = computed.stats->get("default", key);
    for (int64_t d = 0; d < kDim; ++d) {
      EXPECT_NEAR(a.mean[d], b.mean[d], 1e-4) << key;
      EXPECT_NEAR(a.std[d], b.std[d], 1e-4) << key;
      EXPECT_NEAR(a.min[d], b.min[d], 1e-4) << key;
      EXPECT_NEAR(a.max[d], b.max[d], 1e-4) << key;
    }
  }
}

TEST_F(PipelineDatasetTest, TransformedStatisticsSeeDeltaActionsWithoutPaddedRows) {
  const DataPipeline p = pipeline(
      source_yaml() + "stats_source: compute_transformed\n" +
      "transforms: [{type: DeltaActions}, {type: Normalize, modes: {action: mean_std}}]\n" + kCollator);
  // delta_a[h] = a_{t+h} - s_t = 1000 + h for unpadded rows; column 0 over every window.
  std::vector<double> v;
  for (int64_t length : {5, 8, 6}) {
    for (int64_t t = 0; t < length; ++t) {
      for (int64_t h = 0; h < 4 && t + h < length; ++h) v.push_back(1000.0 + static_cast<double>(h));
    }
  }
  const KeyStats& s = p.stats->get("default", "action");
  double mean = 0;
  for (double x : v) mean += x / static_cast<double>(v.size());
  EXPECT_EQ(s.count, static_cast<int64_t>(v.size()));
  EXPECT_NEAR(s.mean[0], mean, 1e-3);
  EXPECT_NEAR(s.min[0], 1000.0, 1e-3);
  EXPECT_NEAR(s.max[0], 1003.0, 1e-3);
  EXPECT_FALSE(p.stats->has("default", "observation.state"));  // only what Normalize normalizes
  FLUXVLA_EXPECT_THROW_WITH(pipeline(source_yaml() + "stats_source: compute_transformed\n" + kCollator),
                            ConfigError, "compute_transformed needs a Normalize transform");
}

TEST_F(PipelineDatasetTest, ConfigErrorsNameTheKey) {
  const std::string typo = "dataset: {type: LeRobotDataset, root: " + root("a") +
                           ", delta_timestamps: {observation.stat: [0.0]}}\n";
  FLUXVLA_EXPECT_THROW_WITH(pipeline(typo + kCollator), ConfigError, "delta_timestamps.observation.stat",
                            "did you mean 'observation.state'");
  FLUXVLA_EXPECT_THROW_WITH(pipeline(source_yaml("  episodes: [7]\n") + kCollator), Error, "episodes[0]");
  FLUXVLA_EXPECT_THROW_WITH(pipeline(source_yaml() + kCollator +
                                     "transforms: [{type: Normalize, modes: {action: "
                                     "median}}]\n"),
                            ConfigError, "data.transforms[0].modes.action");
  FLUXVLA_EXPECT_THROW_WITH(pipeline(source_yaml() + kCollator + "loader: {batch_sise: 2}\n"), ConfigError,
                            "data.loader.batch_sise", "did you mean 'batch_size'");
  FLUXVLA_EXPECT_THROW_WITH(pipeline(source_yaml("  expected_version: v9.9\n") + kCollator), Error, "v9.9");
}

TEST_F(PipelineDatasetTest, GroupedDatasetsKeepSeparateStatisticsAndTagTheSource) {
  const std::string yaml =
      "dataset:\n  type: ConcatDatasets\n  datasets:\n"
      "    - {type: LeRobotDataset, root: " +
      root("a") +
      ", action_horizon: 2, stats_group: a}\n"
      "    - {type: LeRobotDataset, root: " +
      root("b") +
      ", action_horizon: 2, stats_group: b}\n"
      "stats_source: compute\n"
      "transforms: [{type: Normalize, modes: {action: min_max}}]\n" +
      kCollator;
  const DataPipeline p = pipeline(yaml);
  EXPECT_EQ(p.source->size(), 19 + 8);
  EXPECT_EQ(p.stats->groups(), (std::vector<std::string>{"a", "b"}));
  Sample first = p.source->get({0, 0, 0}), last = p.source->get({26, 0, 0});
  EXPECT_EQ(first.string("source"), "a");
  EXPECT_EQ(last.string("source"), "b");
  // Each group normalized with its own range: both datasets' minima map to -1.
  Sample a = p.source->get({0, 0, 0}), b = p.source->get({19, 0, 0});
  p.transforms->apply(a, 0, 0, 0, true);
  p.transforms->apply(b, 0, 0, 19, true);
  EXPECT_NEAR(a.array("action").at<float>({0, 0}), -1.0, 1e-5);
  EXPECT_NEAR(b.array("action").at<float>({0, 0}), -1.0, 1e-5);
}

TEST_F(PipelineDatasetTest, BalancedSamplingFollowsTheWeights) {
  const std::string yaml =
      "dataset:\n  type: BalancedDatasets\n  epoch_length: 4000\n  weights: [3, 1]\n  datasets:\n"
      "    - {type: LeRobotDataset, root: " +
      root("a") +
      ", stats_group: a}\n"
      "    - {type: LeRobotDataset, root: " +
      root("b") + ", stats_group: b}\n" + kCollator;
  const DataPipeline p = pipeline(yaml);
  auto* balanced = dynamic_cast<BalancedDatasets*>(p.source.get());
  ASSERT_NE(balanced, nullptr);
  int64_t from_a = 0;
  std::set<int64_t> seen_b;
  for (int64_t i = 0; i < 4000; ++i) {
    const auto [child, local] = balanced->locate(0, i);
    from_a += child == 0;
    if (child == 1) seen_b.insert(local);
  }
  EXPECT_NEAR(from_a / 4000.0, 0.75, 0.03);
  EXPECT_EQ(seen_b.size(), 8u);  // every sample of the small dataset is used
  // The plan is a function of (seed, epoch): an independently built pipeline draws the same one,
  // a different seed does not, and each epoch is reshuffled.
  const DataPipeline again = pipeline(yaml);
  const DataPipeline reseeded = pipeline(yaml.substr(0, yaml.find("  datasets:")) + "  seed: 12345\n" +
                                         yaml.substr(yaml.find("  datasets:")));
  auto* balanced_again = dynamic_cast<BalancedDatasets*>(again.source.get());
  auto* balanced_reseeded = dynamic_cast<BalancedDatasets*>(reseeded.source.get());
  ASSERT_NE(balanced_again, nullptr);
  ASSERT_NE(balanced_reseeded, nullptr);
  std::vector<std::pair<size_t, int64_t>> e0, e1, e0_again, e0_reseeded;
  for (int64_t i = 0; i < 4000; ++i) {
    e0.push_back(balanced->locate(0, i));
    e1.push_back(balanced->locate(1, i));
    e0_again.push_back(balanced_again->locate(0, i));
    e0_reseeded.push_back(balanced_reseeded->locate(0, i));
  }
  EXPECT_EQ(e0, e0_again);
  EXPECT_NE(e0, e0_reseeded);
  EXPECT_NE(e0, e1);  // reshuffled per epoch
  // Asking for epoch 1 in between does not disturb epoch 0 (the plan cache is keyed by epoch).
  EXPECT_EQ(balanced->locate(0, 1234), e0[1234]);
}

// Both combinators serve one fps (windows and chunk timing use it): children recorded at other
// rates are refused, naming the child.
TEST_F(PipelineDatasetTest, CombinatorsRefuseChildrenWithDifferentFps) {
  for (const char* type : {"ConcatDatasets", "BalancedDatasets"}) {
    SCOPED_TRACE(type);
    const std::string yaml = std::string("dataset:\n  type: ") + type +
                             "\n  datasets:\n"
                             "    - {type: LeRobotDataset, root: " +
                             root("b") + "}\n    - {type: LeRobotDataset, root: " + root("c") + "}\n" +
                             kCollator;
    FLUXVLA_EXPECT_THROW_WITH(pipeline(yaml), ConfigError,
                              "datasets[1]: fps 20 differs from datasets[0]'s 10");
  }
}

const char* kTransforms = R"(transforms:
  - {type: DeltaActions, mask: [true, true, false]}
  - {type: Normalize, modes: {observation.state: mean_std, action: quantile}, masks: {action: [true, false, true]}}
  - {type: PadDim, dims: {observation.state: 5, action: 5}}
  - {type: RandomCrop, size: [24, 40]}
  - {type: ColorJitter, brightness: 0.3, contrast: 0.3, saturation: 0.3, hue: 0.05}
  - {type: RandomRotation, degrees: 5}
  - {type: ResizeImages, size: [16, 16], interpolation: area}
  - {type: NormalizeImages, mode: minus_one_to_one}
  - {type: PromptTemplate, template: question}
stats_source: compute
)";

TEST_F(PipelineDatasetTest, TransformsRunInOrderAndAugmentationIsSeededPerSample) {
  const DataPipeline p = pipeline(source_yaml() + kTransforms + kCollator);
  auto run = [&](int64_t epoch, int64_t index, bool training) {
    Sample s = p.source->get({index, epoch, 0});
    p.transforms->apply(s, 7, epoch, index, training);
    return s;
  };
  const Sample s = run(0, 3, true);
  EXPECT_EQ(s.array("observation.images.top").shape(), (Shape{1, 3, 16, 16}));
  EXPECT_EQ(s.array("observation.images.top").dtype(), DType::kFloat32);
  EXPECT_EQ(s.array("action").shape(), (Shape{4, 5}));
  EXPECT_EQ(s.array("action_dim_mask").span<bool>()[2], true);
  EXPECT_EQ(s.array("action_dim_mask").span<bool>()[3], false);
  EXPECT_EQ(s.string("prompt"), "In: What action should the robot take to pick cube 0?\nOut:");
  // Same (seed, epoch, index): same augmentation; another index or epoch: another one.
  EXPECT_TRUE(run(0, 3, true).array("observation.images.top").equals(s.array("observation.images.top")));
  EXPECT_FALSE(run(1, 3, true).array("observation.images.top").equals(s.array("observation.images.top")));
  // Inference: deterministic (center crop, no jitter or rotation) whatever the epoch.
  EXPECT_TRUE(run(0, 3, false)
                  .array("observation.images.top")
                  .equals(run(5, 3, false).array("observation.images.top")));
  // The resolved config lists every option of every transform.
  const ConfigValue& resolved = p.transforms->resolved();
  ASSERT_EQ(resolved.size(), 9u);
  EXPECT_NE(resolved.as_list()[6].find("letterbox"), nullptr);
}

TEST_F(PipelineDatasetTest, InverseTransformsRecoverTheRawActionChunk) {
  const DataPipeline p = pipeline(source_yaml() + kTransforms + kCollator);
  const Sample raw = p.source->get({9, 0, 0});
  Sample model = raw;
  p.transforms->apply(model, 7, 0, 9, false);
  Sample out;
  out.set("action", model.array("action"));
  p.transforms->invert(out, raw);
  const Array& back = out.array("action");
  ASSERT_EQ(back.shape(), raw.array("action").shape());
  for (int64_t h = 0; h < 4; ++h) {
    for (int64_t d = 0; d < kDim; ++d) {
      EXPECT_NEAR(back.at<float>({h, d}), raw.array("action").at<float>({h, d}), 2e-3) << h << "," << d;
    }
  }
}

TEST_F(PipelineDatasetTest, LoaderBatchesAreIdenticalForAnyThreadCount) {
  DataPipeline p = pipeline(source_yaml() + kTransforms + kCollator + "loader: {batch_size: 4, seed: 3}\n");
  std::vector<std::vector<Sample>> runs;
  for (int64_t workers : {0, 1, 3}) {
    p.options.loader.num_workers = workers;
    auto loader = p.make_loader();
    EXPECT_EQ(loader->batches_per_epoch(), 4);
    std::vector<Sample> batches;
    for (int i = 0; i < 7; ++i) batches.push_back(loader->next());  // crosses an epoch boundary
    EXPECT_EQ(loader->state(), (LoaderState{1, 3}));
    runs.push_back(std::move(batches));
  }
  for (size_t r = 1; r < runs.size(); ++r) {
    for (size_t b = 0; b < runs[0].size(); ++b) {
      for (const char* key : {"observation.images.top", "action", "index"}) {
        EXPECT_TRUE(runs[r][b].array(key).equals(runs[0][b].array(key)))
            << "run " << r << " batch " << b << " " << key;
      }
      EXPECT_EQ(runs[r][b].strings("prompt"), runs[0][b].strings("prompt"));
    }
  }
  // Every sample of an epoch once (drop_last drops 19 - 16 = 3).
  std::set<double> seen;
  for (size_t b = 0; b < 4; ++b) {
    for (int64_t i = 0; i < 4; ++i) seen.insert(runs[0][b].array("index").value_as_double(i));
  }
  EXPECT_EQ(seen.size(), 16u);
}

TEST_F(PipelineDatasetTest, ResumedLoaderContinuesWithTheSameBatches) {
  DataPipeline p = pipeline(source_yaml() + kCollator + "loader: {batch_size: 3, num_workers: 2}\n");
  auto full = p.make_loader();
  std::vector<Sample> expected;
  LoaderState mid;
  for (int i = 0; i < 10; ++i) {
    if (i == 4) mid = full->state();
    expected.push_back(full->next());
  }
  auto resumed = p.make_loader(0, 1, mid);
  for (int i = 4; i < 10; ++i) {
    EXPECT_TRUE(resumed->next().array("index").equals(expected[i].array("index"))) << "batch " << i;
  }
  // Two ranks see disjoint halves.
  auto r0 = p.make_loader(0, 2), r1 = p.make_loader(1, 2);
  std::set<double> i0, i1;
  for (int b = 0; b < 3; ++b) {
    const Sample x = r0->next(), y = r1->next();
    for (int64_t k = 0; k < 3; ++k)
      i0.insert(x.array("index").value_as_double(k)), i1.insert(y.array("index").value_as_double(k));
  }
  for (double v : i0) EXPECT_EQ(i1.count(v), 0u) << v;
}

TEST_F(PipelineDatasetTest, LoaderErrorsNameTheBatchAndSample) {
  DataPipeline p = pipeline(source_yaml() + "transforms: [{type: CenterCrop, size: [64, 64]}]\n" + kCollator +
                            "loader: {batch_size: 2, num_workers: 2, shuffle: false}\n");
  auto loader = p.make_loader();
  FLUXVLA_EXPECT_THROW_WITH(loader->next(), InvalidArgument, "epoch 0 batch 0 sample 0",
                            "data.transforms[0] (CenterCrop)",
                            "crop [64, 64] larger than the image [32, 48]");
}

TEST_F(PipelineDatasetTest, ConcatKeysJoinsAlongTheLastAxisAndNamesShapeMismatches) {
  const TransformPipeline p = TransformPipeline::build(
      registry_, parse_yaml("[{type: ConcatKeys, keys: [observation.state, poses], out: observation.state}]"),
      "data.transforms", TransformEnv{});
  Sample s;
  s.set("observation.state", Array::from_vector<float>({1, 2, 3, 4}, {2, 2}));   // [T=2, 2]
  s.set("poses", Array::from_vector<double>({10, 11, 12, 20, 21, 22}, {2, 3}));  // [T=2, 3] float64
  p.apply(s, 0, 0, 0, false);
  EXPECT_FALSE(s.contains("poses"));
  EXPECT_TRUE(s.array("observation.state")
                  .equals(Array::from_vector<float>({1, 2, 10, 11, 12, 3, 4, 20, 21, 22}, {2, 5})));
  Sample bad;
  bad.set("observation.state", Array::from_vector<float>({1, 2, 3, 4}, {2, 2}));
  bad.set("poses", Array::from_vector<float>({1, 2, 3}, {1, 3}));
  FLUXVLA_EXPECT_THROW_WITH(p.apply(bad, 0, 0, 0, false), InvalidArgument, "data.transforms[0] (ConcatKeys)",
                            "'poses' is float32[1, 3]", "except in the last axis");
  FLUXVLA_EXPECT_THROW_WITH(
      TransformPipeline::build(registry_, parse_yaml("[{type: ConcatKeys, keys: [a], out: b}]"), "t",
                               TransformEnv{}),
      ConfigError, "at least two keys");
}

TEST_F(PipelineDatasetTest, LiveObservationsGiveTheSameModelInputsAsTheDataset) {
  const DataPipeline p = pipeline(source_yaml() + kTransforms + kCollator);
  auto adapter = build_online_adapter(registry_, p.resolved, p.stats, p.source->fps());
  auto dataset = lerobot::LeRobotDataset::open(root("a"));
  // Episode 1, frames 0..3, fed step by step as a robot would.
  for (int64_t f = 0; f < 4; ++f) {
    const int64_t index = 5 + f;
    Sample offline = p.source->get({index, 0, 0});
    p.transforms->apply(offline, 0, 0, f, false);
    Sample frame = dataset->frame(1, f, {"observation.state", "observation.images.top", "task"});
    const Sample live = adapter->prepare(frame);
    for (const char* key : {"observation.images.top", "observation.state", "observation.state_is_pad",
                            "observation.images.top_is_pad", "observation.state_dim_mask"}) {
      EXPECT_TRUE(live.array(key).equals(offline.array(key))) << key << " at frame " << f;
    }
    EXPECT_EQ(live.string("prompt"), offline.string("prompt"));
    // The inverse maps the (here: offline target) chunk back to the raw actions.
    const Array robot = adapter->postprocess(offline.array("action"));
    const Sample raw = p.source->get({index, 0, 0});
    EXPECT_NEAR(robot.at<float>({0, 0}), raw.array("action").at<float>({0, 0}), 2e-3);
  }
  FLUXVLA_EXPECT_THROW_WITH(OnlineAdapter({{"action", {0, 1}}}, p.transforms, 10), InvalidArgument, "future");
}

}  // namespace
}  // namespace fluxvla::data
