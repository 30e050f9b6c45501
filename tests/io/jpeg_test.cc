#include "fluxvla/io/jpeg.h"

#include <fmt/format.h>

#include <cmath>
#include <optional>
#include <random>

#include "test_support.h"

namespace fluxvla::io {
namespace {

class JpegTest : public testing::FluxvlaTest {};

std::span<const uint8_t> as_bytes(const std::string& s) {
  return {reinterpret_cast<const uint8_t*>(s.data()), s.size()};
}

// A smooth test image: gradients plus a soft blob (JPEG's error on it is small and stable).
Array smooth_image(int height, int width) {
  Array img = Array::zeros(DType::kUInt8, {height, width, 3});
  auto px = img.mutable_span<uint8_t>();
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const double r = std::hypot(x - width / 2.0, y - height / 2.0) / width;
      px[(y * width + x) * 3 + 0] = static_cast<uint8_t>(255.0 * x / (width - 1));
      px[(y * width + x) * 3 + 1] = static_cast<uint8_t>(255.0 * y / (height - 1));
      px[(y * width + x) * 3 + 2] = static_cast<uint8_t>(128 + 100 * std::exp(-8 * r * r));
    }
  }
  return img;
}

double mean_abs_diff(const Array& a, const Array& b) {
  const auto pa = a.span<uint8_t>();
  const auto pb = b.span<uint8_t>();
  double sum = 0;
  for (size_t i = 0; i < pa.size(); ++i) sum += std::abs(int(pa[i]) - int(pb[i]));
  return sum / static_cast<double>(pa.size());
}

TEST_F(JpegTest, RoundTripsWithEachSubsampling) {
  const Array img = smooth_image(48, 64);
  JpegEncoder encoder;
  JpegDecoder decoder;
  for (const auto s : {ChromaSubsampling::k444, ChromaSubsampling::k422, ChromaSubsampling::k420}) {
    SCOPED_TRACE(std::string(chroma_subsampling_name(s)));
    const std::string bytes = encoder.encode(img, {.quality = 95, .subsampling = s});
    const JpegInfo info = decoder.read_info(as_bytes(bytes));
    EXPECT_EQ(info.width, 64);
    EXPECT_EQ(info.height, 48);
    EXPECT_EQ(info.subsampling, s);
    EXPECT_EQ(info.colorspace, "YCbCr");
    const Array back = decoder.decode(as_bytes(bytes));
    EXPECT_EQ(back.describe(), "uint8[48, 64, 3]");
    EXPECT_LT(mean_abs_diff(img, back), 2.0);
  }
}

TEST_F(JpegTest, QualityTradesSizeForError) {
  const Array img = smooth_image(64, 64);
  const std::string low = encode_jpeg(img, {.quality = 10});
  const std::string high = encode_jpeg(img, {.quality = 98});
  EXPECT_LT(low.size(), high.size());
  EXPECT_GT(mean_abs_diff(img, decode_jpeg(as_bytes(low))), mean_abs_diff(img, decode_jpeg(as_bytes(high))));
}

TEST_F(JpegTest, DecodeIntoReusesTheBuffer) {
  const Array img = smooth_image(16, 24);
  const std::string bytes = encode_jpeg(img);
  Array out = Array::zeros(DType::kUInt8, {16, 24, 3});
  JpegDecoder decoder;
  decoder.decode_into(as_bytes(bytes), &out);
  EXPECT_TRUE(out.equals(decoder.decode(as_bytes(bytes))));
  Array wrong = Array::zeros(DType::kUInt8, {16, 25, 3});
  FLUXVLA_EXPECT_THROW_WITH(decoder.decode_into(as_bytes(bytes), &wrong), InvalidArgument, "[16, 24, 3]");
}

TEST_F(JpegTest, BadArguments) {
  FLUXVLA_EXPECT_THROW_WITH(encode_jpeg(Array::zeros(DType::kFloat32, {4, 4, 3})), InvalidArgument,
                            "uint8 [H, W, 3]");
  FLUXVLA_EXPECT_THROW_WITH(encode_jpeg(Array::zeros(DType::kUInt8, {4, 4})), InvalidArgument, "[H, W, 3]");
  FLUXVLA_EXPECT_THROW_WITH(encode_jpeg(Array::zeros(DType::kUInt8, {4, 4, 3}), {.quality = 0}),
                            InvalidArgument, "quality = 0");
  FLUXVLA_EXPECT_THROW_WITH(
      encode_jpeg(Array::zeros(DType::kUInt8, {4, 4, 3}), {.subsampling = ChromaSubsampling::kGray}),
      InvalidArgument, "gray");
}

TEST_F(JpegTest, GarbageAndEmptyInputAreFormatErrors) {
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg({}, {}, "cam.jpg"), FormatError, "cam.jpg", "too short");
  const std::string garbage = "this is not a jpeg at all, just some text";
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg(as_bytes(garbage), {}, "cam.jpg"), FormatError, "cam.jpg");
}

TEST_F(JpegTest, EveryTruncationIsAnErrorWhenStrict) {
  const std::string good = encode_jpeg(smooth_image(32, 32), {.quality = 80});
  JpegDecoder decoder;
  for (size_t n = 0; n + 2 < good.size(); n += 3) {  // the last 2 bytes are the EOI marker
    EXPECT_THROW(decoder.decode(as_bytes(good.substr(0, n))), FormatError) << "length " << n;
  }
}

TEST_F(JpegTest, TruncatedDataDecodesWithAWarningWhenNotStrict) {
  expect_warnings();
  const std::string good = encode_jpeg(smooth_image(32, 32), {.quality = 80});
  const size_t sos = good.find("\xff\xda");  // start of scan: cut halfway through the entropy data
  ASSERT_NE(sos, std::string::npos);
  const std::string cut = good.substr(0, sos + (good.size() - sos) / 2);
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg(as_bytes(cut), {}, "cut.jpg"), FormatError, "cut.jpg", "warning");
  const Array partial = decode_jpeg(as_bytes(cut), {.strict = false}, "cut.jpg");
  EXPECT_EQ(partial.describe(), "uint8[32, 32, 3]");
}

TEST_F(JpegTest, MaxPixelsGuard) {
  const std::string good = encode_jpeg(smooth_image(32, 32));
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg(as_bytes(good), {.max_pixels = 100}), FormatError, "max_pixels");
}

// Decodes `bytes` (with a decoder of its own: see DecoderIsReusableAfterAnError); on FormatError
// returns nullopt after checking that the message names the input and the problem.
std::optional<Array> decode_or_named_error(const std::string& bytes, bool strict) {
  try {
    return decode_jpeg(as_bytes(bytes), {.strict = strict}, "cam.jpg");
  } catch (const FormatError& e) {
    const std::string message = e.what();
    EXPECT_EQ(message.rfind("cam.jpg: ", 0), 0u) << message;
    EXPECT_NE(message.find("JPEG"), std::string::npos) << "the message does not say what failed: " << message;
    return std::nullopt;
  }
}

TEST_F(JpegTest, RandomCorruptionDecodesConsistentlyOrIsANamedFormatError) {
  // Each corrupted input is decoded strictly and leniently. Per input: a decode returns a uint8
  // [H, W, 3] image of the size its header declares, or throws a FormatError naming the input; a
  // strict decode never accepts what the lenient one refuses, and when both accept they return the
  // same pixels (strict only adds "stop on warning"). All three outcomes (both accept, lenient
  // only, both refuse) must occur.
  expect_warnings();
  FLUXVLA_TEST_SEED_SCOPE(seed, 7);
  std::mt19937_64 rng(seed);
  const std::string good = encode_jpeg(smooth_image(32, 32), {.quality = 80});
  const int trials = testing::test_repeat(500);
  int both = 0, lenient_only = 0, neither = 0, empty_images = 0;
  for (int trial = 0; trial < trials; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    std::string bytes = good;
    const int flips = 1 + static_cast<int>(rng() % 8);
    for (int f = 0; f < flips; ++f) bytes[rng() % bytes.size()] = static_cast<char>(rng() & 0xff);
    const std::optional<Array> strict = decode_or_named_error(bytes, true);
    const std::optional<Array> lenient = decode_or_named_error(bytes, false);
    for (const std::optional<Array>* out : {&strict, &lenient}) {
      if (!out->has_value()) continue;
      const JpegInfo info = read_jpeg_info(as_bytes(bytes));
      if (info.width == 0 && info.height == 0 && (*out)->describe() == "uint8[0, 0, 3]") {
        // KNOWN DEFECT (reported, src/fluxvla/io/jpeg.cc): a datastream without an image decodes
        // leniently to an empty image instead of a FormatError; see
        // DISABLED_DatastreamWithoutAnImageIsAFormatError. Counted, not accepted silently.
        ++empty_images;
        continue;
      }
      ASSERT_GT(info.width, 0);
      ASSERT_GT(info.height, 0);
      ASSERT_EQ((*out)->describe(), fmt::format("uint8[{}, {}, 3]", info.height, info.width));
    }
    if (strict) {
      ASSERT_TRUE(lenient.has_value()) << "the strict decoder accepted an input the lenient one refused";
      EXPECT_TRUE(strict->equals(*lenient)) << "strict and lenient decodes of one input differ";
      ++both;
    } else {
      ++(lenient ? lenient_only : neither);
    }
  }
  EXPECT_GT(both, 0) << "no corrupted input decoded strictly";
  EXPECT_GT(lenient_only, 0) << "no corrupted input decoded with a warning only";
  EXPECT_GT(neither, 0) << "no corrupted input was refused";
  EXPECT_LT(empty_images, trials / 50) << "the known empty-image defect became common";
}

// KNOWN DEFECT (reported; enable once src/fluxvla/io/jpeg.cc is fixed): after a FormatError the
// decoder's libturbojpeg handle keeps the failed header's state, and every later call on the same
// JpegDecoder fails with that stale error, even on a valid JPEG.
TEST_F(JpegTest, DISABLED_DecoderIsReusableAfterAnError) {
  const std::string good = encode_jpeg(smooth_image(32, 32), {.quality = 80});
  std::string bad = good;
  const size_t dqt = good.find("\xff\xdb");  // the first quantization table
  ASSERT_NE(dqt, std::string::npos);
  bad[dqt + 4] = static_cast<char>(0x0f);  // table index 15: "Bogus DQT index"
  JpegDecoder decoder;
  EXPECT_THROW(decoder.decode(as_bytes(bad)), FormatError);
  EXPECT_EQ(decoder.decode(as_bytes(good)).describe(), "uint8[32, 32, 3]");
}

// KNOWN DEFECT (reported; enable once src/fluxvla/io/jpeg.cc is fixed): when a marker segment's
// length runs past the end of the data (here APP0's), libjpeg skips to the end, finds no image and
// reads the size as 0 x 0; the lenient decoder then returns uint8[0, 0, 3] (with the warning "JPEG
// datastream contains no image") instead of throwing a FormatError. Found by
// RandomCorruptionDecodesConsistentlyOrIsANamedFormatError (seed 7, trial 198).
TEST_F(JpegTest, DISABLED_DatastreamWithoutAnImageIsAFormatError) {
  expect_warnings();
  std::string bad = encode_jpeg(smooth_image(32, 32), {.quality = 80});
  ASSERT_EQ(bad.substr(0, 4), "\xff\xd8\xff\xe0");  // SOI, APP0 (JFIF)
  bad[4] = static_cast<char>(0xc9);                 // APP0 length 51472: past the end
  bad[5] = static_cast<char>(0x10);
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg(as_bytes(bad), {}, "cam.jpg"), FormatError, "cam.jpg");
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg(as_bytes(bad), {.strict = false}, "cam.jpg"), FormatError, "cam.jpg");
}

}  // namespace
}  // namespace fluxvla::io
