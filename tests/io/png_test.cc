#include "fluxvla/io/png.h"

#include "fluxvla/core/error.h"
#include "fluxvla/core/rng.h"
#include "test_support.h"

namespace fluxvla::io {
namespace {

class PngTest : public testing::FluxvlaTest {};

Array random_image(uint64_t seed) {
  Rng rng(seed);
  Array img = Array::zeros(DType::kUInt8, {17, 23, 3});
  for (auto& v : img.mutable_span<uint8_t>()) v = static_cast<uint8_t>(rng.uniform_int(0, 255));
  return img;
}

TEST_F(PngTest, RoundTripIsLossless) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 3);
  const Array img = random_image(seed);
  const std::string png = encode_png(img);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  EXPECT_TRUE(decode_png({reinterpret_cast<const uint8_t*>(png.data()), png.size()}).equals(img));
}

TEST_F(PngTest, CorruptAndTruncatedDataAreErrors) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 4);
  const std::string png = encode_png(random_image(seed));
  for (size_t cut : {size_t{0}, size_t{8}, size_t{30}, png.size() / 2, png.size() - 13}) {
    EXPECT_THROW(decode_png({reinterpret_cast<const uint8_t*>(png.data()), cut}, "frame 7"), FormatError)
        << cut;
  }
  std::string flipped = png;
  flipped[png.size() / 2] ^= 0x55;
  FLUXVLA_EXPECT_THROW_WITH(
      decode_png({reinterpret_cast<const uint8_t*>(flipped.data()), flipped.size()}, "frame 7"), FormatError,
      "frame 7");
  FLUXVLA_EXPECT_THROW_WITH(encode_png(Array::zeros(DType::kFloat32, {2, 2, 3})), InvalidArgument,
                            "uint8 [H, W, 3]");
}

}  // namespace
}  // namespace fluxvla::io
