#include "fluxvla/io/video_concat.h"

#include "fluxvla/io/video_decoder.h"
#include "fluxvla/io/video_encoder.h"
#include "fluxvla/io/video_probe.h"
#include "test_support.h"
#include "video_test_frames.h"

namespace fluxvla::io {
namespace {

namespace fs = std::filesystem;
using namespace testing_video;
using testing::TempDir;

class VideoConcatTest : public testing::FluxvlaTest {};

// Episodes of different lengths; frame j of episode e carries global index offset(e) + j.
void check_concat(VideoCodec codec, int size) {
  TempDir dir;
  const std::vector<int64_t> lengths = {7, 4, 9};
  std::vector<fs::path> inputs;
  int64_t global = 0;
  VideoEncoderOptions options;
  options.codec = codec;
  options.fps = 15;
  for (size_t e = 0; e < lengths.size(); ++e) {
    inputs.push_back(dir.path() / fmt::format("episode_{:06d}.mp4", e));
    encode_video(inputs.back(), make_frames(lengths[e], size, size, global), options);
    global += lengths[e];
  }
  const fs::path out = dir.path() / "file-000.mp4";
  const std::vector<VideoSegment> segments = concat_videos(inputs, out);
  ASSERT_EQ(segments.size(), 3u);
  int64_t offset = 0;
  for (size_t e = 0; e < segments.size(); ++e) {
    EXPECT_EQ(segments[e].num_frames, lengths[e]);
    EXPECT_EQ(segments[e].offset_frames, offset);
    EXPECT_DOUBLE_EQ(segments[e].from_timestamp_s, static_cast<double>(offset) / 15);  // offset_frames / fps
    EXPECT_DOUBLE_EQ(segments[e].to_timestamp_s, static_cast<double>(offset + lengths[e]) / 15);
    offset += lengths[e];
  }
  const MediaStreamInfo s = probe_video(out).streams[0];
  EXPECT_EQ(s.num_frames, global);
  for (int64_t k = 0; k < global; ++k) EXPECT_NEAR(s.timestamps_s[k], k / 15.0, 1e-9) << k;
  // Frame j of episode e, looked up the LeRobot v3 way (from_timestamp + j / fps), is the same
  // picture as frame j of the episode's own file: the bitstream was copied, not re-encoded.
  VideoDecoder joined(out);
  for (size_t e = 0; e < segments.size(); ++e) {
    VideoDecoder own(inputs[e]);
    std::vector<double> local, shifted;
    for (int64_t j = 0; j < lengths[e]; ++j) {
      local.push_back(j / 15.0);
      shifted.push_back(segments[e].from_timestamp_s + j / 15.0);
    }
    const Array a = own.decode_at(local);
    const Array b = joined.decode_at(shifted);
    EXPECT_TRUE(a.equals(b)) << "episode " << e;
    for (int64_t j = 0; j < lengths[e]; ++j)
      EXPECT_EQ(decoded_level(b, j), (segments[e].offset_frames + j) % kLevels);
  }
}

TEST_F(VideoConcatTest, Av1EpisodesJoinWithExactOffsets) { check_concat(VideoCodec::kAv1, 64); }
TEST_F(VideoConcatTest, H264EpisodesWithBFramesJoinWithExactOffsets) { check_concat(VideoCodec::kH264, 32); }

TEST_F(VideoConcatTest, IncompatibleInputsAreRefusedAndNothingIsWritten) {
  TempDir dir;
  const fs::path a = dir.path() / "a.mp4", b = dir.path() / "b.mp4", c = dir.path() / "c.mp4";
  encode_video(a, make_frames(3, 64, 64));
  encode_video(b, make_frames(3, 64, 96));
  VideoEncoderOptions fast;
  fast.fps = 10;
  encode_video(c, make_frames(3, 64, 64), fast);
  const fs::path out = dir.path() / "out.mp4";
  FLUXVLA_EXPECT_THROW_WITH(concat_videos({a, b}, out), FormatError, "b.mp4", "size");
  FLUXVLA_EXPECT_THROW_WITH(concat_videos({a, c}, out), FormatError, "c.mp4");
  FLUXVLA_EXPECT_THROW_WITH(concat_videos({}, out), InvalidArgument, "no inputs");
  FLUXVLA_EXPECT_THROW_WITH(concat_videos({a, dir.write("junk.mp4", "junk")}, out), FormatError, "junk.mp4");
  EXPECT_FALSE(fs::exists(out));
  int entries = 0;
  for (const auto& entry : fs::directory_iterator(dir.path())) {
    (void)entry;
    ++entries;
  }
  EXPECT_EQ(entries, 4);  // no temporary left behind
}

}  // namespace
}  // namespace fluxvla::io
