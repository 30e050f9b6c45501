// Windows, normalization formulas and statistics, the sharded sampler, the collator and the
// image kernels: everything of the sample pipeline that needs no dataset on disk.
#include <cmath>
#include <numeric>
#include <set>

#include "fluxvla/core/error.h"
#include "fluxvla/data/pipeline/collator.h"
#include "fluxvla/data/pipeline/image_ops.h"
#include "fluxvla/data/pipeline/normalization.h"
#include "fluxvla/data/pipeline/sampler.h"
#include "fluxvla/data/pipeline/windows.h"
#include "test_support.h"

namespace fluxvla::data {
namespace {

class PipelineCoreTest : public testing::FluxvlaTest {};

TEST_F(PipelineCoreTest, WindowsClampAtEpisodeEndsAndMarkPadding) {
  const WindowFrames start = window_frames(0, 5, {-2, -1, 0});
  EXPECT_EQ(start.frames, (std::vector<int64_t>{0, 0, 0}));
  EXPECT_EQ(start.is_pad, (std::vector<bool>{true, true, false}));
  const WindowFrames end = window_frames(3, 5, {0, 1, 2, 3});
  EXPECT_EQ(end.frames, (std::vector<int64_t>{3, 4, 4, 4}));
  EXPECT_EQ(end.is_pad, (std::vector<bool>{false, false, true, true}));
  EXPECT_FALSE(window_frames(2, 5, {-1, 0, 1}).any_pad());
  FLUXVLA_EXPECT_THROW_WITH(window_frames(5, 5, {0}), InvalidArgument, "anchor 5");
}

TEST_F(PipelineCoreTest, DeltaTimestampsBecomeFrameOffsetsOrNameTheBadValue) {
  const auto w = windows_from_delta_timestamps(
      {{"observation.state", {-0.1, 0.0}}, {"action", {0.0, 1.0 / 30}}}, 30, 1e-4);
  ASSERT_EQ(w.size(), 2u);
  EXPECT_EQ(w[0].key, "action");
  EXPECT_EQ(w[0].offsets, (std::vector<int64_t>{0, 1}));
  EXPECT_EQ(w[1].offsets, (std::vector<int64_t>{-3, 0}));
  FLUXVLA_EXPECT_THROW_WITH(windows_from_delta_timestamps({{"observation.state", {0.0, 0.05}}}, 30, 1e-4),
                            ConfigError, "delta_timestamps.observation.state[1]", "0.05");
}

KeyStats hand_stats() {
  KeyStats s;
  s.count = 10;
  s.mean = {1.0, -2.0};
  s.std = {2.0, 0.5};
  s.min = {-3.0, -4.0};
  s.max = {5.0, 0.0};
  s.q01 = {-2.0, -3.5};
  s.q99 = {4.0, -0.5};
  s.q10 = {-1.0, -3.0};
  s.q90 = {3.0, -1.0};
  return s;
}

TEST_F(PipelineCoreTest, NormalizationModesMatchTheirFormulasAndInvertExactly) {
  const KeyStats s = hand_stats();
  const double eps = 1e-6;
  const std::vector<float> x = {2.0f, -1.0f, -3.0f, 0.0f};  // two rows of D = 2
  struct Case {
    NormMode mode;
    std::vector<double> expected;
  };
  const Case cases[] = {
      {NormMode::kMeanStd,
       {(2 - 1) / (2 + eps), (-1 + 2) / (0.5 + eps), (-3 - 1) / (2 + eps), (0 + 2) / (0.5 + eps)}},
      {NormMode::kMinMax,
       {2 * (2 + 3) / (8 + eps) - 1, 2 * (-1 + 4) / (4 + eps) - 1, 2 * 0 / (8 + eps) - 1,
        2 * 4 / (4 + eps) - 1}},
      {NormMode::kQuantile,
       {2 * (2 + 2) / (6 + eps) - 1, 2 * (-1 + 3.5) / (3 + eps) - 1, 2 * (-1) / (6 + eps) - 1,
        2 * 3.5 / (3 + eps) - 1}},
      {NormMode::kQuantile10,
       {2 * 3 / (4 + eps) - 1, 2 * 2 / (2 + eps) - 1, 2 * (-2) / (4 + eps) - 1, 2 * 3 / (2 + eps) - 1}},
      {NormMode::kIdentity, {2, -1, -3, 0}},
  };
  for (const Case& c : cases) {
    std::vector<float> y = x;
    normalize(c.mode, s, y, {}, "test");
    for (size_t i = 0; i < y.size(); ++i)
      EXPECT_NEAR(y[i], c.expected[i], 1e-6) << norm_mode_name(c.mode) << " " << i;
    denormalize(c.mode, s, y, {}, "test");
    for (size_t i = 0; i < y.size(); ++i)
      EXPECT_NEAR(y[i], x[i], 2e-6) << norm_mode_name(c.mode) << " inverse " << i;
  }
}

TEST_F(PipelineCoreTest, NormalizationMaskLeavesUnmaskedDimensionsAlone) {
  std::vector<float> y = {2.0f, -1.0f};
  normalize(NormMode::kMeanStd, hand_stats(), y, {true, false}, "test");
  EXPECT_NEAR(y[0], 0.5, 1e-6);
  EXPECT_EQ(y[1], -1.0f);
  denormalize(NormMode::kMeanStd, hand_stats(), y, {true, false}, "test");
  EXPECT_NEAR(y[0], 2.0, 1e-6);
  EXPECT_EQ(y[1], -1.0f);
}

TEST_F(PipelineCoreTest, NormalizationErrorsNameWhatIsMissing) {
  KeyStats s = hand_stats();
  s.q01.clear();
  std::vector<float> y = {1, 2};
  FLUXVLA_EXPECT_THROW_WITH(normalize(NormMode::kQuantile, s, y, {}, "'action'"), InvalidArgument, "'action'",
                            "needs the statistic 'q01'");
  std::vector<float> odd = {1, 2, 3};
  FLUXVLA_EXPECT_THROW_WITH(normalize(NormMode::kMeanStd, s, odd, {}, "'action'"), InvalidArgument,
                            "not a multiple of the statistics' dimension 2");
  FLUXVLA_EXPECT_THROW_WITH(normalize(NormMode::kMeanStd, s, y, {true}, "'action'"), InvalidArgument,
                            "mask has 1");
}

TEST_F(PipelineCoreTest, ComputedStatisticsMatchHandValuesAndNumpyQuantiles) {
  // Column 0: 0..100 (numpy: quantile(q) = 100 q exactly); column 1: constant 7.
  std::vector<double> v;
  for (int i = 0; i <= 100; ++i) {
    v.push_back(100 - i);
    v.push_back(7);
  }
  const KeyStats s = compute_key_stats(v, 101, 2);
  EXPECT_EQ(s.count, 101);
  EXPECT_DOUBLE_EQ(s.mean[0], 50);
  EXPECT_NEAR(s.std[0], std::sqrt(850.0), 1e-12);  // population variance of 0..100 = 850
  EXPECT_DOUBLE_EQ(s.q01[0], 1);
  EXPECT_DOUBLE_EQ(s.q10[0], 10);
  EXPECT_DOUBLE_EQ(s.q99[0], 99);
  EXPECT_DOUBLE_EQ(s.min[1], 7);
  EXPECT_DOUBLE_EQ(s.std[1], 0);
  // Four values: numpy.quantile([1, 2, 3, 10], 0.9) = 3 + 0.7 * 7 = 7.9.
  const KeyStats four = compute_key_stats(std::vector<double>{3, 10, 1, 2}, 4, 1);
  EXPECT_NEAR(four.q90[0], 7.9, 1e-12);
}

TEST_F(PipelineCoreTest, StatisticsFileRoundTripsAndRejectsBadFiles) {
  testing::TempDir dir;
  NormalizationStats stats;
  stats.set("default", "action", hand_stats());
  stats.set("aloha", "observation.state", hand_stats());
  stats.save(dir.path() / "stats.json");
  EXPECT_TRUE(NormalizationStats::load(dir.path() / "stats.json") == stats);
  FLUXVLA_EXPECT_THROW_WITH(NormalizationStats::from_json("{", "x.json"), FormatError, "x.json",
                            "not valid JSON");
  FLUXVLA_EXPECT_THROW_WITH(
      NormalizationStats::from_json(
          R"({"format": "fluxvla.stats/1", "groups": {"g": {"a": {"mean": [1], "std": [1, 2]}}}})", "x.json"),
      FormatError, "groups.g.a.std", "2 values");
  FLUXVLA_EXPECT_THROW_WITH(stats.get("default", "acton"), InvalidArgument, "no key 'acton'", "action");
  FLUXVLA_EXPECT_THROW_WITH(NormalizationStats::load(dir.path() / "missing.json"), IoError, "missing.json");
}

TEST_F(PipelineCoreTest, ShardsAreDisjointAndCoverEveryIndexForManyShapes) {
  for (int64_t n : {1, 7, 64, 101}) {
    for (int64_t world : {1, 2, 3, 4}) {
      for (int64_t workers : {1, 2, 3}) {
        for (bool drop_last : {false, true}) {
          if (drop_last && n < world) continue;
          std::multiset<int64_t> seen;
          int64_t total = 0;
          for (int64_t r = 0; r < world; ++r) {
            for (int64_t w = 0; w < workers; ++w) {
              ShardedSampler s(n, true, drop_last, 9, {r, world, w, workers});
              const auto idx = s.epoch_indices(3);
              EXPECT_EQ(static_cast<int64_t>(idx.size()), s.shard_size());
              total += static_cast<int64_t>(idx.size());
              seen.insert(idx.begin(), idx.end());
            }
          }
          const std::set<int64_t> distinct(seen.begin(), seen.end());
          const std::string shape = "n=" + std::to_string(n) + " world=" + std::to_string(world) +
                                    " workers=" + std::to_string(workers) +
                                    " drop_last=" + std::to_string(drop_last);
          if (drop_last) {
            EXPECT_EQ(total, (n / world) * world) << shape;
            EXPECT_EQ(static_cast<int64_t>(distinct.size()), total) << shape << ": shards overlap";
          } else {
            EXPECT_EQ(static_cast<int64_t>(distinct.size()), n) << shape << ": not every index is visited";
            EXPECT_EQ(total, (n + world - 1) / world * world) << shape;
          }
        }
      }
    }
  }
}

TEST_F(PipelineCoreTest, SamplerReshufflesPerEpochDeterministically) {
  ShardedSampler a(50, true, false, 1, {}), b(50, true, false, 1, {}), c(50, true, false, 2, {});
  EXPECT_EQ(a.epoch_indices(0), b.epoch_indices(0));
  EXPECT_NE(a.epoch_indices(0), a.epoch_indices(1));
  EXPECT_NE(a.epoch_indices(0), c.epoch_indices(0));
  std::vector<int64_t> sorted = a.epoch_indices(4);
  std::sort(sorted.begin(), sorted.end());
  std::vector<int64_t> all(50);
  std::iota(all.begin(), all.end(), 0);
  EXPECT_EQ(sorted, all);
  ShardedSampler ordered(5, false, false, 1, {});
  EXPECT_EQ(ordered.epoch_indices(7), (std::vector<int64_t>{0, 1, 2, 3, 4}));
  FLUXVLA_EXPECT_THROW_WITH(ShardedSampler(5, true, false, 0, {2, 2, 0, 1}), InvalidArgument, "rank 2");
}

Sample token_sample(std::vector<int64_t> tokens, const std::string& task, float weight) {
  Sample s;
  const int64_t n = static_cast<int64_t>(tokens.size());
  s.set("lang.tokens", Array::from_vector(tokens, {n}));
  s.set("observation.state", Array::from_vector(std::vector<float>{weight, 2 * weight}, {2}));
  s.set("task", task);
  s.set("weight", static_cast<double>(weight));
  return s;
}

TEST_F(PipelineCoreTest, CollatorStacksPadsAndKeepsMetadata) {
  DictCollatorOptions o;
  o.stack = {"observation.*", "weight"};
  o.pad = {{"lang.tokens", -100}};
  DictCollator collator(o);
  const Sample batch = collator.collate({token_sample({1, 2, 3}, "a", 1), token_sample({4}, "b", 2)});
  const Array& tokens = batch.array("lang.tokens");
  EXPECT_EQ(tokens.shape(), (Shape{2, 3}));
  EXPECT_EQ(std::vector<int64_t>(tokens.span<int64_t>().begin(), tokens.span<int64_t>().end()),
            (std::vector<int64_t>{1, 2, 3, 4, -100, -100}));
  EXPECT_EQ(batch.array("observation.state").shape(), (Shape{2, 2}));
  EXPECT_EQ(batch.array("observation.state").at<float>({1, 1}), 4.0f);
  EXPECT_EQ(batch.array("weight").dtype(), DType::kFloat32);
  EXPECT_EQ(batch.strings("task"), (std::vector<std::string>{"a", "b"}));
}

TEST_F(PipelineCoreTest, CollatorRejectsUnlistedKeysAndMismatches) {
  DictCollatorOptions o;
  o.stack = {"observation.state", "weight", "lang.tokens"};
  DictCollator collator(o);
  FLUXVLA_EXPECT_THROW_WITH(collator.collate({token_sample({1, 2}, "a", 1), token_sample({3}, "b", 1)}),
                            InvalidArgument, "collate 'lang.tokens'", "sample 1 is int64[1]", "pad");
  DictCollatorOptions strict;
  strict.stack = {"observation.state"};
  FLUXVLA_EXPECT_THROW_WITH(DictCollator(strict).collate({token_sample({1}, "a", 1)}), InvalidArgument,
                            "key 'lang.tokens' is not listed");
  Sample extra = token_sample({1}, "a", 1);
  extra.set("reward", 1.0);
  FLUXVLA_EXPECT_THROW_WITH(collator.collate({token_sample({1}, "a", 1), extra}), InvalidArgument,
                            "sample 1 has keys");
  FLUXVLA_EXPECT_THROW_WITH(collator.collate({}), InvalidArgument, "no samples");
}

Array gradient_image(int64_t h, int64_t w) {
  Array a = Array::zeros(DType::kUInt8, {h, w, 3});
  for (int64_t y = 0; y < h; ++y) {
    for (int64_t x = 0; x < w; ++x) {
      a.mutable_at<uint8_t>({y, x, 0}) = static_cast<uint8_t>(x * 255 / std::max<int64_t>(1, w - 1));
      a.mutable_at<uint8_t>({y, x, 1}) = static_cast<uint8_t>(y * 255 / std::max<int64_t>(1, h - 1));
      a.mutable_at<uint8_t>({y, x, 2}) = static_cast<uint8_t>((x + y) % 256);
    }
  }
  return a;
}

TEST_F(PipelineCoreTest, AreaResizeByAnIntegerFactorIsTheBlockMean) {
  const Array img = gradient_image(8, 8);
  const Array small = image::resize(img, 4, 4, image::Filter::kArea);
  ASSERT_EQ(small.shape(), (Shape{4, 4, 3}));
  for (int64_t y = 0; y < 4; ++y) {
    for (int64_t x = 0; x < 4; ++x) {
      for (int64_t c = 0; c < 3; ++c) {
        double sum = 0;
        for (int64_t dy = 0; dy < 2; ++dy)
          for (int64_t dx = 0; dx < 2; ++dx) sum += img.at<uint8_t>({2 * y + dy, 2 * x + dx, c});
        EXPECT_EQ(small.at<uint8_t>({y, x, c}), static_cast<uint8_t>(std::floor(sum / 4 + 0.5)))
            << y << "," << x;
      }
    }
  }
  EXPECT_TRUE(image::resize(img, 8, 8, image::Filter::kBilinear).equals(img));  // same size: unchanged
}

TEST_F(PipelineCoreTest, LetterboxKeepsAspectAndPads) {
  const Array img = gradient_image(10, 20);
  const Array out = image::letterbox(img, 20, 20, image::Filter::kBilinear, 7);
  ASSERT_EQ(out.shape(), (Shape{20, 20, 3}));
  EXPECT_EQ(out.at<uint8_t>({0, 10, 0}), 7);   // top band padded
  EXPECT_EQ(out.at<uint8_t>({19, 10, 0}), 7);  // bottom band padded
  EXPECT_NE(out.at<uint8_t>({10, 19, 0}), 7);  // content spans the width
}

TEST_F(PipelineCoreTest, CropRotateAndChwConversion) {
  const Array img = gradient_image(6, 8);
  const Array c = image::crop(img, 1, 2, 3, 4);
  EXPECT_EQ(c.at<uint8_t>({0, 0, 0}), img.at<uint8_t>({1, 2, 0}));
  EXPECT_EQ(c.at<uint8_t>({2, 3, 2}), img.at<uint8_t>({3, 5, 2}));
  FLUXVLA_EXPECT_THROW_WITH(image::crop(img, 4, 0, 3, 4), InvalidArgument, "outside an image of [6, 8]");
  EXPECT_TRUE(image::rotate(img, 0.0, 0).equals(img));
  const Array r = image::rotate(gradient_image(5, 5), 90.0, 0);
  // 90 degrees counter-clockwise: the right column moves to the top row.
  EXPECT_EQ(r.at<uint8_t>({0, 2, 0}), gradient_image(5, 5).at<uint8_t>({2, 4, 0}));
  const Array f = image::to_chw_float(img, {0.5f, 0.5f, 0.5f}, {0.5f, 0.5f, 0.5f});
  ASSERT_EQ(f.shape(), (Shape{3, 6, 8}));
  EXPECT_NEAR(f.at<float>({1, 5, 0}), img.at<uint8_t>({5, 0, 1}) / 255.0 * 2 - 1, 1e-6);
}

TEST_F(PipelineCoreTest, PhotometricAdjustmentsFollowTheirFormulas) {
  Array px = Array::from_vector(std::vector<uint8_t>{100, 50, 200}, {1, 1, 3});
  Array b = px.copy();
  image::adjust_brightness(b, 1.5);
  EXPECT_EQ(b.at<uint8_t>({0, 0, 0}), 150);
  EXPECT_EQ(b.at<uint8_t>({0, 0, 2}), 255);  // clamped
  Array s = px.copy();
  image::adjust_saturation(s, 0.0);  // fully desaturated: every channel the gray value
  const uint8_t gray = static_cast<uint8_t>(std::lround(0.299 * 100 + 0.587 * 50 + 0.114 * 200));
  EXPECT_EQ(s.at<uint8_t>({0, 0, 0}), gray);
  EXPECT_EQ(s.at<uint8_t>({0, 0, 2}), gray);
  Array h = px.copy();
  image::adjust_hue(h, 0.0);
  EXPECT_TRUE(h.equals(px));
  Array full = px.copy();
  image::adjust_hue(full, 0.5);
  image::adjust_hue(full, -0.5);
  for (int64_t c = 0; c < 3; ++c) EXPECT_NEAR(full.at<uint8_t>({0, 0, c}), px.at<uint8_t>({0, 0, c}), 1);
}

}  // namespace
}  // namespace fluxvla::data
