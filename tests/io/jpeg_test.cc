#include "fluxvla/io/jpeg.h"

#include <cmath>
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

TEST_F(JpegTest, RandomCorruptionNeverCrashes) {
  expect_warnings();
  const std::string good = encode_jpeg(smooth_image(32, 32), {.quality = 80});
  const uint32_t seed = 7;
  std::mt19937 rng(seed);
  JpegDecoder decoder;
  int decoded = 0;
  for (int iter = 0; iter < 500; ++iter) {
    std::string bytes = good;
    const int flips = 1 + static_cast<int>(rng() % 8);
    for (int f = 0; f < flips; ++f) bytes[rng() % bytes.size()] = static_cast<char>(rng() & 0xff);
    try {
      const Array out = decoder.decode(as_bytes(bytes), {.strict = (iter % 2) == 0});
      ASSERT_EQ(out.dim(2), 3);
      ++decoded;
    } catch (const FormatError&) {
    }
  }
  SUCCEED() << "seed " << seed << ", decoded " << decoded;
}

}  // namespace
}  // namespace fluxvla::io
