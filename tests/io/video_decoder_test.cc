#include "fluxvla/io/video_decoder.h"

#include <algorithm>
#include <fstream>
#include <optional>
#include <random>

#include "fluxvla/io/video_encoder.h"
#include "test_support.h"
#include "video_test_frames.h"

namespace fluxvla::io {
namespace {

namespace fs = std::filesystem;
using namespace testing_video;
using testing::TempDir;

constexpr int kFrames = 40;
constexpr int kFps = 30;

// Encoded once per test binary: AV1 (LeRobot defaults, g=2) and H.264 (x264 defaults: B-frames,
// keyframe every 8 frames so seeking matters).
class VideoDecoderTest : public testing::FluxvlaTest {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    source_ = new Array(make_frames(kFrames, 64, 64));
    encode_video(av1_path(), *source_);
    VideoEncoderOptions h264;
    h264.codec = VideoCodec::kH264;
    h264.gop = 8;
    h264.crf = 20;
    encode_video(h264_path(), *source_, h264);
  }
  static void TearDownTestSuite() {
    delete source_;
    delete dir_;
  }
  static fs::path av1_path() { return dir_->path() / "av1.mp4"; }
  static fs::path h264_path() { return dir_->path() / "h264.mp4"; }
  static std::string read_bytes(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  }

  static TempDir* dir_;
  static Array* source_;
};
TempDir* VideoDecoderTest::dir_ = nullptr;
Array* VideoDecoderTest::source_ = nullptr;

std::vector<double> frame_times(const std::vector<int>& frames) {
  std::vector<double> ts;
  for (const int f : frames) ts.push_back(static_cast<double>(f) / kFps);
  return ts;
}

TEST_F(VideoDecoderTest, SummaryDescribesTheStream) {
  VideoDecoder decoder(av1_path());
  EXPECT_EQ(decoder.summary().codec, "av1");
  EXPECT_EQ(decoder.summary().decoder, "libdav1d");
  EXPECT_EQ(decoder.summary().width, 64);
  EXPECT_EQ(decoder.summary().pix_fmt, "yuv420p");
  EXPECT_DOUBLE_EQ(decoder.summary().fps, 30.0);
  EXPECT_EQ(decoder.summary().num_index_entries, kFrames);
}

TEST_F(VideoDecoderTest, RandomAccessReturnsTheRightFramesInCallerOrder) {
  for (const fs::path& path : {av1_path(), h264_path()}) {
    SCOPED_TRACE(path.filename().string());
    FLUXVLA_TEST_SEED_SCOPE(seed, 99);
    std::mt19937_64 rng(seed);
    VideoDecoder decoder(path);
    for (int call = 0; call < 12; ++call) {
      std::vector<int> wanted;
      const int n = 1 + static_cast<int>(rng() % 5);
      for (int i = 0; i < n; ++i) wanted.push_back(static_cast<int>(rng() % kFrames));
      if (call == 3) wanted = {39, 0, 20, 20, 0};  // reversed, repeated
      const Array got = decoder.decode_at(frame_times(wanted));
      ASSERT_EQ(got.dim(0), n == 0 ? 0 : static_cast<int64_t>(wanted.size()));
      for (size_t i = 0; i < wanted.size(); ++i) {
        EXPECT_EQ(decoded_level(got, static_cast<int64_t>(i)), wanted[i] % kLevels)
            << "call " << call << " frame " << wanted[i];
      }
    }
  }
}

TEST_F(VideoDecoderTest, EveryFrameOfEachCodecInRandomOrderIsExactVsSequential) {
  for (const fs::path& path : {av1_path(), h264_path()}) {
    SCOPED_TRACE(path.filename().string());
    std::vector<int> all(kFrames);
    for (int i = 0; i < kFrames; ++i) all[i] = i;
    const Array sequential = VideoDecoder(path).decode_at(frame_times(all));
    FLUXVLA_TEST_SEED_SCOPE(seed, 5);
    std::mt19937_64 rng(seed);
    std::shuffle(all.begin(), all.end(), rng);
    VideoDecoder decoder(path);
    for (const int f : all) {
      const Array one = decoder.decode_at(frame_times({f}));
      EXPECT_TRUE(one.equals(sequential.slice(f, f + 1))) << "frame " << f;
    }
    // Decoded error vs the source: yuv420p + codec (see docs/io_media.md for the bound).
    EXPECT_LT(frame_diff(sequential, *source_).mean, 4.0);
  }
}

TEST_F(VideoDecoderTest, ForwardCallsReuseThePositionWithoutSeeking) {
  VideoDecoder decoder(h264_path());
  for (int f = 0; f < kFrames; f += 2) {
    const Array got = decoder.decode_at(frame_times({f, f + 1}));
    EXPECT_EQ(decoded_level(got, 1), (f + 1) % kLevels);
  }
  EXPECT_EQ(decoder.stats().seeks, 1);
  EXPECT_EQ(decoder.stats().frames_decoded, kFrames);
  EXPECT_EQ(decoder.stats().frames_converted, kFrames);
}

TEST_F(VideoDecoderTest, ToleranceErrorsNameFileRequestAndNearestFrame) {
  VideoDecoder decoder(av1_path());
  // Within the default tolerance (1e-4 s): fine.
  EXPECT_EQ(decoded_level(decoder.decode_at(std::vector<double>{10.0 / kFps + 5e-5}), 0), 10 % kLevels);
  FLUXVLA_EXPECT_THROW_WITH(decoder.decode_at(std::vector<double>{10.5 / kFps}), FormatError, "av1.mp4",
                            "requested timestamp 0.350000s", "nearest frame is at 0.333333s");
  FLUXVLA_EXPECT_THROW_WITH(decoder.decode_at(std::vector<double>{2.0}), FormatError,
                            "requested timestamp 2.000000s", "nearest frame is at 1.300000s");
  FLUXVLA_EXPECT_THROW_WITH(decoder.decode_at(std::vector<double>{-0.5}), FormatError,
                            "nearest frame is at 0.000000s");
  // Still usable after errors.
  EXPECT_EQ(decoded_level(decoder.decode_at(std::vector<double>{5.0 / kFps}), 0), 5);
  VideoDecoder loose(av1_path(), {.tolerance_s = 0.02});
  EXPECT_EQ(decoded_level(loose.decode_at(std::vector<double>{10.4 / kFps}), 0), 10 % kLevels);
  FLUXVLA_EXPECT_THROW_WITH(decoder.decode_at(std::vector<double>{std::nan("")}), InvalidArgument,
                            "not finite");
}

TEST_F(VideoDecoderTest, EmptyRequestAndDecodeInto) {
  VideoDecoder decoder(av1_path());
  EXPECT_EQ(decoder.decode_at({}).describe(), "uint8[0, 64, 64, 3]");
  Array out = Array::zeros(DType::kUInt8, {2, 64, 64, 3});
  decoder.decode_into(frame_times({3, 4}), &out);
  EXPECT_EQ(decoded_level(out, 1), 4);
  Array wrong = Array::zeros(DType::kUInt8, {2, 64, 32, 3});
  FLUXVLA_EXPECT_THROW_WITH(decoder.decode_into(frame_times({3, 4}), &wrong), InvalidArgument,
                            "[2, 64, 64, 3]");
}

TEST_F(VideoDecoderTest, MissingAndNonVideoFiles) {
  TempDir dir;
  FLUXVLA_EXPECT_THROW_WITH(VideoDecoder(dir.path() / "none.mp4"), IoError, "none.mp4");
  FLUXVLA_EXPECT_THROW_WITH(VideoDecoder(dir.write("text.mp4", "hello, not a video")), FormatError,
                            "text.mp4");
}

// Offset of the top-level mp4 box `type` ("moov"), or npos. ISO BMFF boxes: 32-bit big-endian size
// (1: a 64-bit size follows the type) then a 4-character type.
size_t top_level_box(const std::string& mp4, const std::string& type) {
  size_t pos = 0;
  while (pos + 8 <= mp4.size()) {
    uint64_t size = 0;
    for (int i = 0; i < 4; ++i) size = size << 8 | static_cast<uint8_t>(mp4[pos + i]);
    if (mp4.compare(pos + 4, 4, type) == 0) return pos;
    if (size == 1 && pos + 16 <= mp4.size()) {
      size = 0;
      for (int i = 8; i < 16; ++i) size = size << 8 | static_cast<uint8_t>(mp4[pos + i]);
    }
    if (size < 8) return std::string::npos;
    pos += size;
  }
  return std::string::npos;
}

// Opens and decodes `wanted` from `path`; on FormatError returns nullopt after checking that the
// message names the file.
std::optional<Array> decode_or_named_error(const fs::path& path, const std::vector<int>& wanted,
                                           bool strict) {
  try {
    VideoDecoder decoder(path, {.strict = strict});
    return decoder.decode_at(frame_times(wanted));
  } catch (const FormatError& e) {
    EXPECT_NE(std::string(e.what()).find(path.filename().string()), std::string::npos)
        << "the error does not name the file: " << e.what();
    return std::nullopt;
  }
}

// Truncated and corrupted files, per input: open or decode fails with a FormatError naming the
// file, or decoding returns the requested frames in the right shape; never a crash (run under ASan
// too).
TEST_F(VideoDecoderTest, TruncatedAndCorruptFilesFailByNameOrDecodeTheRequestedFrames) {
  TempDir dir;
  FLUXVLA_TEST_SEED_SCOPE(seed, 11);
  std::mt19937_64 rng(seed);
  const std::vector<int> wanted = {0, 7, 15, 39};
  for (const fs::path& source : {av1_path(), h264_path()}) {
    SCOPED_TRACE(source.filename().string());
    const std::string good = read_bytes(source);
    const Array reference = VideoDecoder(source).decode_at(frame_times(wanted));
    // FFmpeg's mp4 muxer writes the index (moov) after the frames (mdat): a prefix that ends at or
    // before moov has no index and must fail. A cut inside moov may only succeed if it still
    // decodes the very frames of the whole file.
    const size_t moov = top_level_box(good, "moov");
    ASSERT_NE(moov, std::string::npos);
    ASSERT_NE(top_level_box(good, "mdat"), std::string::npos);
    ASSERT_LT(top_level_box(good, "mdat"), moov);
    for (size_t cut = 0; cut < good.size(); cut += std::max<size_t>(1, good.size() / 37)) {
      SCOPED_TRACE("cut at " + std::to_string(cut) + " of " + std::to_string(good.size()));
      const std::optional<Array> got =
          decode_or_named_error(dir.write("trunc.mp4", good.substr(0, cut)), wanted, false);
      if (cut <= moov) {
        EXPECT_FALSE(got.has_value()) << "a prefix without the moov index decoded";
      }
      if (got) {
        EXPECT_TRUE(got->equals(reference)) << "a truncated file decoded to other frames";
      }
    }
    // Corruption: per input, strict (AV_EF_EXPLODE) never accepts what the lenient decoder
    // refuses, and accepted frames have the requested shape; where both accept they agree.
    const int trials = testing::test_repeat(25);
    int lenient_failed = 0, strict_failed = 0;
    for (int trial = 0; trial < trials; ++trial) {
      SCOPED_TRACE("corruption trial " + std::to_string(trial));
      std::string bytes = good;
      const int flips = 1 + static_cast<int>(rng() % 20);
      for (int f = 0; f < flips; ++f) bytes[rng() % bytes.size()] = static_cast<char>(rng() & 0xff);
      const fs::path p = dir.write("corrupt.mp4", bytes);
      const std::optional<Array> lenient = decode_or_named_error(p, wanted, false);
      const std::optional<Array> strict = decode_or_named_error(p, wanted, true);
      for (const std::optional<Array>* out : {&lenient, &strict}) {
        if (*out) {
          EXPECT_EQ((*out)->describe(), "uint8[4, 64, 64, 3]");
        }
      }
      if (strict) {
        ASSERT_TRUE(lenient.has_value()) << "the strict decoder accepted an input the lenient one refused";
        EXPECT_TRUE(strict->equals(*lenient)) << "strict and lenient decodes of one input differ";
      }
      lenient_failed += !lenient;
      strict_failed += !strict;
    }
    // Both outcomes occur (about half of the inputs decode leniently with these flip counts).
    EXPECT_LT(lenient_failed, trials) << "no corrupted input decoded";
    EXPECT_GT(strict_failed, 0) << "no corrupted input was refused";
  }
}

}  // namespace
}  // namespace fluxvla::io
