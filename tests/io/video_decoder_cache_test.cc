#include "fluxvla/io/video_decoder_cache.h"

#include "fluxvla/io/video_encoder.h"
#include "test_support.h"
#include "video_test_frames.h"

namespace fluxvla::io {
namespace {

namespace fs = std::filesystem;
using namespace testing_video;
using testing::TempDir;

class VideoDecoderCacheTest : public testing::FluxvlaTest {};

TEST_F(VideoDecoderCacheTest, KeepsTheMostRecentlyUsedDecodersOpen) {
  TempDir dir;
  std::vector<fs::path> files;
  for (int i = 0; i < 3; ++i) {
    files.push_back(dir.path() / fmt::format("ep{}.mp4", i));
    encode_video(files.back(), make_frames(4, 32, 32, i), {.codec = VideoCodec::kH264});
  }
  VideoDecoderCache cache(2);
  const std::vector<double> t0 = {0.0};
  EXPECT_EQ(decoded_level(cache.decode_at(files[0], t0), 0), 0);
  EXPECT_EQ(decoded_level(cache.decode_at(files[1], t0), 0), 1);
  EXPECT_EQ(decoded_level(cache.decode_at(files[0], t0), 0), 0);  // hit; 0 is now most recent
  EXPECT_EQ(cache.hits(), 1);
  EXPECT_EQ(decoded_level(cache.decode_at(files[2], t0), 0), 2);  // evicts 1
  EXPECT_EQ(cache.size(), 2u);
  cache.get(files[0]);
  EXPECT_EQ(cache.hits(), 2);
  cache.get(files[1]);  // reopened
  EXPECT_EQ(cache.misses(), 4);
  // The open decoder keeps its position: a forward request on a cached file does not seek.
  VideoDecoder& d = cache.get(files[1]);
  const int64_t seeks = d.stats().seeks;
  d.decode_at(std::vector<double>{0.0});
  d.decode_at(std::vector<double>{1.0 / 30});
  EXPECT_EQ(d.stats().seeks, seeks + 1);
  FLUXVLA_EXPECT_THROW_WITH(cache.get(dir.path() / "missing.mp4"), IoError, "missing.mp4");
  EXPECT_EQ(cache.size(), 2u);
  FLUXVLA_EXPECT_THROW_WITH(VideoDecoderCache(0), InvalidArgument, "capacity");
}

}  // namespace
}  // namespace fluxvla::io
