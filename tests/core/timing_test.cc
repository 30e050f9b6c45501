#include "fluxvla/core/timing.h"

#include "test_support.h"

namespace fluxvla {
namespace {

class TimingTest : public testing::FluxvlaTest {};

TEST_F(TimingTest, PercentilesMatchNumpyLinear) {
  // numpy.percentile([1, 2, 3, 4, 10], [50, 90, 99]) -> 3.0, 7.6, 9.76
  const std::vector<double> sorted = {1, 2, 3, 4, 10};
  EXPECT_DOUBLE_EQ(percentile_sorted(sorted, 0.5), 3.0);
  EXPECT_DOUBLE_EQ(percentile_sorted(sorted, 0.9), 7.6);
  EXPECT_NEAR(percentile_sorted(sorted, 0.99), 9.76, 1e-12);
  EXPECT_DOUBLE_EQ(percentile_sorted({5}, 0.99), 5.0);
  FLUXVLA_EXPECT_THROW_WITH(percentile_sorted({}, 0.5), InvalidArgument, "no samples");
  FLUXVLA_EXPECT_THROW_WITH(percentile_sorted({1}, 1.5), InvalidArgument, "outside [0, 1]");
}

TEST_F(TimingTest, RecorderSummary) {
  LatencyRecorder r;
  EXPECT_EQ(r.summary().count, 0u);
  for (double v : {0.004, 0.001, 0.003, 0.002}) r.add(v);
  const LatencySummary s = r.summary();
  EXPECT_EQ(s.count, 4u);
  EXPECT_DOUBLE_EQ(s.min_s, 0.001);
  EXPECT_DOUBLE_EQ(s.max_s, 0.004);
  EXPECT_DOUBLE_EQ(s.mean_s, 0.0025);
  EXPECT_DOUBLE_EQ(s.p50_s, 0.0025);
  EXPECT_NE(s.to_string().find("p50=2.500ms"), std::string::npos) << s.to_string();
}

TEST_F(TimingTest, StopwatchIsMonotonic) {
  Stopwatch w;
  const double a = w.elapsed_s();
  const double b = w.elapsed_s();
  EXPECT_GE(a, 0.0);
  EXPECT_GE(b, a);
  EXPECT_GT(monotonic_seconds(), 0.0);
}

}  // namespace
}  // namespace fluxvla
