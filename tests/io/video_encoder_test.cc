#include "fluxvla/io/video_encoder.h"

#include "fluxvla/io/video_decoder.h"
#include "fluxvla/io/video_probe.h"
#include "test_support.h"
#include "video_test_frames.h"

namespace fluxvla::io {
namespace {

namespace fs = std::filesystem;
using namespace testing_video;
using testing::TempDir;

class VideoEncoderTest : public testing::FluxvlaTest {};

TEST_F(VideoEncoderTest, Av1WithLeRobotDefaults) {
  TempDir dir;
  const fs::path path = dir.path() / "ep.mp4";
  const Array frames = make_frames(10, 64, 96);
  EXPECT_EQ(encode_video(path, frames), "libsvtav1");
  const MediaFileInfo info = probe_video(path);
  ASSERT_EQ(info.streams.size(), 1u);
  const MediaStreamInfo& s = info.streams[0];
  EXPECT_EQ(s.codec, "av1");
  EXPECT_EQ(s.pix_fmt, "yuv420p");
  EXPECT_EQ(s.width, 96);
  EXPECT_EQ(s.height, 64);
  EXPECT_DOUBLE_EQ(s.fps, 30.0);
  EXPECT_EQ(s.num_frames, 10);
  EXPECT_GE(s.num_keyframes, 1);
  ASSERT_EQ(s.timestamps_s.size(), 10u);
  for (int k = 0; k < 10; ++k) EXPECT_NEAR(s.timestamps_s[k], k / 30.0, 1e-9);
  EXPECT_NEAR(s.end_s, 10 / 30.0, 1e-9);
  // Decodes back close to the source (yuv420p + crf 30).
  VideoDecoder decoder(path);
  std::vector<double> ts;
  for (int k = 0; k < 10; ++k) ts.push_back(k / 30.0);
  const Array back = decoder.decode_at(ts);
  for (int k = 0; k < 10; ++k) EXPECT_EQ(decoded_level(back, k), k % kLevels);
  EXPECT_LT(frame_diff(back, frames).mean, 4.0);
}

TEST_F(VideoEncoderTest, SmallFramesFallBackToLibaom) {
  TempDir dir;
  const fs::path path = dir.path() / "small.mp4";
  EXPECT_EQ(encode_video(path, make_frames(4, 32, 48)), "libaom-av1");
  const MediaFileInfo info = probe_video(path);
  EXPECT_EQ(info.streams[0].codec, "av1");
  EXPECT_EQ(info.streams[0].num_frames, 4);
}

TEST_F(VideoEncoderTest, H264) {
  TempDir dir;
  const fs::path path = dir.path() / "h.mp4";
  VideoEncoderOptions options;
  options.codec = VideoCodec::kH264;
  options.fps = 10;
  EXPECT_EQ(encode_video(path, make_frames(12, 32, 32), options), "libx264");
  const MediaStreamInfo s = probe_video(path).streams[0];
  EXPECT_EQ(s.codec, "h264");
  EXPECT_EQ(s.num_frames, 12);
  for (int k = 0; k < 12; ++k) EXPECT_NEAR(s.timestamps_s[k], k / 10.0, 1e-9);
}

TEST_F(VideoEncoderTest, BadArgumentsAndAtomicity) {
  TempDir dir;
  const fs::path path = dir.path() / "x.mp4";
  FLUXVLA_EXPECT_THROW_WITH(VideoEncoder(path, 63, 64), InvalidArgument, "63x64", "even");
  FLUXVLA_EXPECT_THROW_WITH(VideoEncoder(path, 64, 64, {.fps = 0}), InvalidArgument, "fps = 0");
  FLUXVLA_EXPECT_THROW_WITH(VideoEncoder(path, 64, 64, {.gop = 0}), InvalidArgument, "gop = 0");
  {
    VideoEncoder encoder(path, 64, 64);
    encoder.add_frame(make_frames(1, 64, 64).reshape({64, 64, 3}));
    FLUXVLA_EXPECT_THROW_WITH(encoder.add_frame(Array::zeros(DType::kUInt8, {32, 64, 3})), InvalidArgument,
                              "[64, 64, 3]");
  }  // never finished: nothing is published and the temporary is gone
  EXPECT_FALSE(fs::exists(path));
  EXPECT_TRUE(fs::is_empty(dir.path()));
}

}  // namespace
}  // namespace fluxvla::io
