#include "fluxvla/core/dtype.h"

#include <cmath>
#include <limits>

#include "test_support.h"

namespace fluxvla {
namespace {

class DTypeTest : public testing::FluxvlaTest {};

TEST_F(DTypeTest, NamesAndSizes) {
  EXPECT_EQ(dtype_name(DType::kBFloat16), "bfloat16");
  EXPECT_EQ(dtype_from_name("int16"), DType::kInt16);
  EXPECT_EQ(dtype_from_name("float128"), std::nullopt);
  EXPECT_EQ(dtype_size(DType::kBool), 1u);
  EXPECT_EQ(dtype_size(DType::kFloat16), 2u);
  EXPECT_EQ(dtype_size(DType::kInt64), 8u);
  EXPECT_TRUE(is_floating(DType::kBFloat16));
  EXPECT_FALSE(is_floating(DType::kInt32));
}

TEST_F(DTypeTest, Float16KnownValues) {
  EXPECT_EQ(Float16::from_float(1.0f).bits, 0x3c00);
  EXPECT_EQ(Float16::from_float(-2.0f).bits, 0xc000);
  EXPECT_EQ(Float16::from_float(65504.0f).bits, 0x7bff);            // max finite
  EXPECT_EQ(Float16::from_float(65520.0f).bits, 0x7c00);            // rounds to inf
  EXPECT_EQ(Float16::from_float(5.9604645e-08f).bits, 0x0001);      // smallest subnormal
  EXPECT_EQ(Float16::from_float(2.9802322e-08f).bits, 0x0000);      // half of it: ties to even -> 0
  EXPECT_EQ(Float16::from_float(1.0f + 1.0f / 2048).bits, 0x3c00);  // tie -> even
  EXPECT_EQ(Float16::from_float(1.0f + 3.0f / 2048).bits, 0x3c02);  // tie -> even (up)
  EXPECT_TRUE(std::isnan(Float16::from_float(std::numeric_limits<float>::quiet_NaN()).to_float()));
  EXPECT_EQ(Float16{0x3555}.to_float(), 0.333251953125f);
}

TEST_F(DTypeTest, EveryFloat16RoundTripsThroughFloat) {
  for (uint32_t bits = 0; bits <= 0xffff; ++bits) {
    const Float16 h{static_cast<uint16_t>(bits)};
    const float f = h.to_float();
    if (std::isnan(f)) {
      EXPECT_TRUE(std::isnan(Float16::from_float(f).to_float()));
      continue;
    }
    ASSERT_EQ(Float16::from_float(f).bits, h.bits) << std::hex << bits;
  }
}

TEST_F(DTypeTest, BFloat16RoundsToNearestEven) {
  EXPECT_EQ(BFloat16::from_float(1.0f).bits, 0x3f80);
  EXPECT_EQ(BFloat16{0x3f80}.to_float(), 1.0f);
  // 1 + 2^-8 is exactly halfway between bf16 1.0 and 1.0078125: ties to even (1.0).
  EXPECT_EQ(BFloat16::from_float(1.0f + 1.0f / 256).bits, 0x3f80);
  EXPECT_EQ(BFloat16::from_float(1.0f + 3.0f / 256).bits, 0x3f82);
  EXPECT_TRUE(std::isnan(BFloat16::from_float(std::numeric_limits<float>::quiet_NaN()).to_float()));
  for (uint32_t bits = 0; bits <= 0xffff; ++bits) {
    const BFloat16 b{static_cast<uint16_t>(bits)};
    if (std::isnan(b.to_float())) continue;
    ASSERT_EQ(BFloat16::from_float(b.to_float()).bits, b.bits) << std::hex << bits;
  }
}

}  // namespace
}  // namespace fluxvla
