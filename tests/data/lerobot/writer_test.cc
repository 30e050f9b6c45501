// LeRobotDatasetWriter's parallel-recording path: an episode whose videos were encoded outside
// the writer (add_frame_without_videos + save_episode_with_videos) gives byte-identical files to
// save_episode() from the same frames; mistakes are errors that leave the dataset unchanged.
#include "fluxvla/data/lerobot/writer.h"

#include <cmath>
#include <map>

#include "fluxvla/core/error.h"
#include "fluxvla/core/rng.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/io/video_encoder.h"
#include "test_support.h"

namespace fluxvla::data::lerobot {
namespace {

namespace fs = std::filesystem;

class WriterTest : public fluxvla::testing::FluxvlaTest {
 protected:
  static std::vector<FeatureSpec> features() {
    std::vector<FeatureSpec> f(2);
    f[0].key = "observation.state";
    f[0].dtype = "float32";
    f[0].shape = {2};
    f[1].key = "observation.images.top";
    f[1].dtype = "video";
    f[1].shape = {32, 32, 3};
    return f;
  }
  static LeRobotWriterOptions options(FormatVersion v) {
    LeRobotWriterOptions o;
    o.version = v;
    o.fps = 10;
    o.video.codec = io::VideoCodec::kH264;
    o.video.num_threads = 1;
    return o;
  }
  // Episode e, frame t: a state and a frame whose brightness encodes (e, t).
  static Sample frame(int e, int t) {
    Sample s;
    s.set("observation.state", Array::from_vector<float>({float(e), float(t)}, {2}));
    Array img = Array::zeros(DType::kUInt8, {32, 32, 3});
    for (auto& p : img.mutable_span<uint8_t>()) p = static_cast<uint8_t>(40 + 10 * t + 60 * e);
    s.set("observation.images.top", img);
    s.set("task", e == 0 ? "first" : "second");
    return s;
  }
  static Array video(int e, int n) {
    Array v = Array::zeros(DType::kUInt8, {n, 32, 32, 3});
    for (int t = 0; t < n; ++t) {
      const Array f = frame(e, t).array("observation.images.top");
      std::memcpy(static_cast<uint8_t*>(v.raw_mutable()) + t * f.nbytes(), f.raw(), f.nbytes());
    }
    return v;
  }
  fluxvla::testing::TempDir dir_;
};

TEST_F(WriterTest, PreEncodedVideosGiveTheSameDatasetAsSaveEpisode) {
  for (const FormatVersion v : {FormatVersion::kV30, FormatVersion::kV21}) {
    SCOPED_TRACE(v == FormatVersion::kV30 ? "v3.0" : "v2.1");
    const fs::path a = dir_.path() / (v == FormatVersion::kV30 ? "a30" : "a21");
    const fs::path b = dir_.path() / (v == FormatVersion::kV30 ? "b30" : "b21");
    auto direct = LeRobotDatasetWriter::create(a, features(), options(v));
    auto parallel = LeRobotDatasetWriter::create(b, features(), options(v));
    const int lengths[2] = {5, 7};
    for (int e = 0; e < 2; ++e) {
      for (int t = 0; t < lengths[e]; ++t) direct->add_frame(frame(e, t));
      direct->save_episode();
      for (int t = 0; t < lengths[e]; ++t) {
        Sample s = frame(e, t);
        s.erase("observation.images.top");
        parallel->add_frame_without_videos(s);
      }
      const Array frames = video(e, lengths[e]);
      io::VideoEncoderOptions enc = options(v).video;
      enc.fps = 10;
      const fs::path mp4 = dir_.path() / ("episode" + std::to_string(e) + ".mp4");
      io::encode_video(mp4, frames, enc);
      parallel->save_episode_with_videos({{"observation.images.top", {mp4, camera_statistics(frames, v)}}});
    }
    EXPECT_EQ(fluxvla::testing::read_tree(a), fluxvla::testing::read_tree(b));
  }
}

// The histogram path of the camera statistics against the generic one (every sampled pixel
// value / 255 through compute_feature_stats, which sorts for the quantiles): order statistics are
// identical, mean / std agree to rounding. 150 frames exercise LeRobot's frame sample (100 of them).
TEST_F(WriterTest, CameraStatisticsFromHistogramsEqualTheSortedComputation) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 17);
  Rng rng(seed);
  const int64_t n = 150, h = 12, w = 10;
  Array frames = Array::zeros(DType::kUInt8, {n, h, w, 3});
  auto px = frames.mutable_span<uint8_t>();
  for (size_t i = 0; i < px.size(); ++i)
    px[i] = static_cast<uint8_t>(rng.uniform_int(i % 3 == 0 ? 20 : 0, i % 3 == 2 ? 90 : 255));
  const FeatureStats fast = camera_statistics(frames, FormatVersion::kV30);
  std::vector<double> values;
  int64_t rows = 0;
  // LeRobot's sample of 150 frames: 100 evenly spaced indices.
  for (int64_t i = 0; i < 100; ++i) {
    const int64_t f = std::llround(static_cast<double>(i) * (n - 1) / 99.0);
    for (int64_t p = 0; p < h * w * 3; ++p) values.push_back(px[f * h * w * 3 + p] / 255.0);
    rows += h * w;
  }
  const FeatureStats slow = compute_feature_stats(values, rows, 3, true);
  for (const char* stat : {"min", "max", "q01", "q10", "q50", "q90", "q99"})
    EXPECT_EQ(fast.get(stat), slow.get(stat)) << stat;
  for (const char* stat : {"mean", "std"}) {
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(fast.get(stat)[c], slow.get(stat)[c], 1e-12) << stat << c;
  }
  EXPECT_EQ(fast.get("count"), (std::vector<double>{100}));
  EXPECT_EQ(fast.shape, (Shape{3, 1, 1}));
}

TEST_F(WriterTest, MistakesAreErrorsAndLeaveTheDatasetAsItWas) {
  const fs::path root = dir_.path() / "d";
  auto w = LeRobotDatasetWriter::create(root, features(), options(FormatVersion::kV30));
  Sample s = frame(0, 0);
  w->add_frame(s);
  s.erase("observation.images.top");
  FLUXVLA_EXPECT_THROW_WITH(w->add_frame_without_videos(s), InvalidArgument, "started with add_frame");
  w->clear_episode();
  for (int t = 0; t < 3; ++t) w->add_frame_without_videos(s);
  FLUXVLA_EXPECT_THROW_WITH(w->save_episode(), InvalidArgument, "buffered without videos");
  FLUXVLA_EXPECT_THROW_WITH(w->save_episode_with_videos({}), InvalidArgument,
                            "no video for camera 'observation.images.top'");
  const fs::path short_mp4 = dir_.path() / "short.mp4";
  io::VideoEncoderOptions enc = options(FormatVersion::kV30).video;
  enc.fps = 10;
  io::encode_video(short_mp4, video(0, 2), enc);
  const auto before = fluxvla::testing::read_tree(root);
  FLUXVLA_EXPECT_THROW_WITH(
      w->save_episode_with_videos(
          {{"observation.images.top", {short_mp4, camera_statistics(video(0, 2), FormatVersion::kV30)}}}),
      InvalidArgument, "short.mp4", "holds 2 frames, the episode has 3");
  EXPECT_EQ(fluxvla::testing::read_tree(root), before);
  EXPECT_EQ(w->num_episodes(), 0);
  FLUXVLA_EXPECT_THROW_WITH(w->save_episode_with_videos({{"observation.images.top", {short_mp4, {}}},
                                                         {"observation.images.side", {short_mp4, {}}}}),
                            InvalidArgument, "'observation.images.side' is not a video camera");
  FLUXVLA_EXPECT_THROW_WITH(
      camera_statistics(Array::zeros(DType::kFloat32, {2, 4, 4, 3}), FormatVersion::kV30), InvalidArgument,
      "uint8 [N, H, W, 3]");
}

}  // namespace
}  // namespace fluxvla::data::lerobot
