#include "fluxvla/runtime/postprocess/trajectory.h"

#include <gtest/gtest.h>

#include <cmath>

#include "fluxvla/core/error.h"
#include "test_support.h"

namespace fluxvla::postprocess {
namespace {

class TrajectoryTest : public fluxvla::testing::FluxvlaTest {};

TEST_F(TrajectoryTest, LayoutChecksNameTheProblem) {
  Trajectory t = Trajectory::zeros(4, 2, 0.0, 0.1, false);
  t.check_layout("x");
  t.positions.pop_back();
  FLUXVLA_EXPECT_THROW_WITH(t.check_layout("chunk"), InvalidArgument, "chunk: positions has 7 values",
                            "horizon 4 x dim 2");
  t = Trajectory::zeros(4, 2, 0.0, -0.1, false);
  FLUXVLA_EXPECT_THROW_WITH(t.check_layout("chunk"), InvalidArgument, "period_s = -0.1");
  t = Trajectory::zeros(4, 2, NAN, 0.1, false);
  FLUXVLA_EXPECT_THROW_WITH(t.check_layout("chunk"), InvalidArgument, "start_time_s");
  t = Trajectory::zeros(0, 2, 0, 0.1, false);
  FLUXVLA_EXPECT_THROW_WITH(t.check_layout("chunk"), InvalidArgument, "empty trajectory");
  t = Trajectory::zeros(4, 2, 0.0, 0.1, true);
  t.accelerations.resize(3);
  FLUXVLA_EXPECT_THROW_WITH(t.check_layout("chunk"), InvalidArgument, "accelerations has 3 values");
}

TEST_F(TrajectoryTest, SampleLinearInterpolatesAndClamps) {
  Trajectory t = Trajectory::zeros(3, 1, 1.0, 0.5, true);
  t.positions = {0.0, 1.0, 3.0};
  t.velocities = {2.0, 4.0, 0.0};
  t.accelerations = {4.0, -8.0, 0.0};
  EXPECT_DOUBLE_EQ(sample_linear(t, 0, 1.25).position, 0.5);
  EXPECT_DOUBLE_EQ(sample_linear(t, 0, 1.25).velocity, 3.0);
  EXPECT_DOUBLE_EQ(sample_linear(t, 0, 1.75).acceleration, -4.0);
  EXPECT_DOUBLE_EQ(sample_linear(t, 0, 0.0).position, 0.0);   // before the start: first row
  EXPECT_DOUBLE_EQ(sample_linear(t, 0, 10.0).position, 3.0);  // after the end: last row
  EXPECT_DOUBLE_EQ(t.end_time_s(), 2.0);
}

TEST_F(TrajectoryTest, ReshapeKeepsCapacity) {
  Trajectory t = Trajectory::zeros(50, 12, 0, 0.1, true);
  const double* p = t.positions.data();
  t.reshape(50, 12, true);
  EXPECT_EQ(t.positions.data(), p);
  t.reshape(10, 2, false);
  EXPECT_FALSE(t.has_velocities());
  EXPECT_EQ(t.positions.size(), 20u);
}

}  // namespace
}  // namespace fluxvla::postprocess
