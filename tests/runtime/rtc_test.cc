// RTC alignment (runtime/rtc.h): fractional shifts, clamping, capability refusals.
#include "fluxvla/runtime/rtc.h"

#include <gtest/gtest.h>

#include "fluxvla/core/error.h"

namespace fluxvla::runtime {
namespace {

Array ramp(int64_t h, int64_t d) {
  Array a = Array::zeros(DType::kFloat32, {h, d});
  auto s = a.mutable_span<float>();
  for (int64_t i = 0; i < h; ++i)
    for (int64_t c = 0; c < d; ++c) s[i * d + c] = static_cast<float>(10 * i + c);
  return a;
}

TEST(RtcAlign, IntegerShiftDropsExecutedRowsAndRepeatsTheLast) {
  const Array p = ramp(5, 2);
  const AlignedPrefix a = align_previous_chunk(p, 1.0, 1.2, 0.1, 5);
  EXPECT_NEAR(a.delta, 2.0, 1e-12);
  EXPECT_EQ(a.remaining, 3);
  const auto o = a.prefix.span<float>();
  EXPECT_FLOAT_EQ(o[0], 20);
  EXPECT_FLOAT_EQ(o[1], 21);
  EXPECT_FLOAT_EQ(o[2 * 2], 40);
  EXPECT_FLOAT_EQ(o[3 * 2], 40);  // past the end: the last planned row
  EXPECT_FLOAT_EQ(o[4 * 2 + 1], 41);
}

TEST(RtcAlign, FractionalShiftInterpolatesLinearly) {
  const Array p = ramp(4, 1);
  const AlignedPrefix a = align_previous_chunk(p, 0.0, 0.025, 0.1, 4);  // delta = 0.25
  EXPECT_EQ(a.remaining, 3);                                            // 0.25, 1.25, 2.25 <= 3; 3.25 is past
  const auto o = a.prefix.span<float>();
  EXPECT_FLOAT_EQ(o[0], 2.5f);
  EXPECT_FLOAT_EQ(o[2], 22.5f);
  EXPECT_FLOAT_EQ(o[3], 30.0f);
}

TEST(RtcAlign, ChunkFullyConsumedLeavesNothingRemaining) {
  const AlignedPrefix a = align_previous_chunk(ramp(3, 1), 0.0, 0.5, 0.1, 3);
  EXPECT_EQ(a.remaining, 0);
  EXPECT_FLOAT_EQ(a.prefix.span<float>()[0], 20.0f);
}

TEST(RtcAlign, RejectsQueriesBeforeTheChunkAndBadShapes) {
  EXPECT_THROW(align_previous_chunk(ramp(3, 1), 1.0, 0.9, 0.1, 3), InvalidArgument);
  EXPECT_THROW(align_previous_chunk(Array::zeros(DType::kFloat32, {3}), 0, 0, 0.1, 3), InvalidArgument);
  EXPECT_THROW(align_previous_chunk(ramp(3, 1), 0, 0, 0.0, 3), InvalidArgument);
  EXPECT_THROW(align_previous_chunk(ramp(3, 1), 0, 0, 0.1, 0), InvalidArgument);
}

TEST(RtcAlign, DelayStepsRoundsUpExceptOnExactMultiples) {
  EXPECT_EQ(delay_steps(0.0, 0.05), 0);
  EXPECT_EQ(delay_steps(0.01, 0.05), 1);
  EXPECT_EQ(delay_steps(0.1, 0.05), 2);
  EXPECT_EQ(delay_steps(0.1001, 0.05), 3);
}

TEST(RtcCapabilities, RefusalsNameTheMissingAbility) {
  RtcCapabilities none;
  EXPECT_TRUE(none.supports(RtcRoute::kNone));
  EXPECT_FALSE(none.supports(RtcRoute::kPrefix));
  EXPECT_NE(none.refusal(RtcRoute::kGuidanceVjp).find("flow"), std::string::npos);
  RtcCapabilities flow{.prefix = true, .guidance = true, .trained_max_delay = 0};
  EXPECT_TRUE(flow.supports(RtcRoute::kGuidanceDirect));
  EXPECT_FALSE(flow.supports(RtcRoute::kTrainingTime));
  EXPECT_NE(flow.refusal(RtcRoute::kTrainingTime).find("rtc_max_delay"), std::string::npos);
  flow.trained_max_delay = 4;
  EXPECT_TRUE(flow.supports(RtcRoute::kTrainingTime));
  EXPECT_EQ(parse_rtc_route("guidance_vjp"), RtcRoute::kGuidanceVjp);
  EXPECT_THROW(parse_rtc_route("vjp"), InvalidArgument);
}

}  // namespace
}  // namespace fluxvla::runtime
