#include "fluxvla/runtime/postprocess/jerk_filter.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "fluxvla/runtime/postprocess/jerk_profile.h"
#include "test_support.h"
#include "test_util.h"

namespace fluxvla::postprocess {
namespace {

using testing::build;
using testing::limit_ratio;
using testing::random_reference;
using testing::test_repeat;

class JerkFilterTest : public fluxvla::testing::FluxvlaTest {};

TEST_F(JerkFilterTest, RandomReferencesNeverViolateLimitsInEitherMode) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 41);
  Rng rng(seed);
  for (int c = 0; c < test_repeat(40); ++c) {
    const int64_t H = rng.uniform_int(3, 60), D = rng.uniform_int(1, 6);
    const double dt = rng.uniform(0.005, 0.1);
    const double V = rng.uniform(0.3, 5), A = rng.uniform(1, 20), J = rng.uniform(2, 80);
    const bool settle = rng.bernoulli(0.5);
    const int64_t E = rng.uniform_int(0, 20);
    auto pp = build(fmt::format("{{type: JerkLimitedFilter, mode: {}, settle_steps: {}, max_velocity: [{}], "
                                "max_acceleration: [{}], max_jerk: [{}]}}",
                                settle ? "settle" : "tracking", E, V, A, J),
                    H, D);
    const Trajectory ref = random_reference(&rng, H, D, 0, dt, 1.0, 0.05);
    Trajectory out;
    const PostProcessReport& report = pp->process(ref, &out);
    ASSERT_EQ(report.num_fallbacks, 0) << "case " << c << ": " << report.summary();
    if (settle && E > 0) {
      ASSERT_NEAR(report.settle_compression, double(H - 1 + E) / (H - 1), 1e-12);
    }
    for (int64_t d = 0; d < D; ++d) {
      ASSERT_EQ(report.joints[d].status, JointStatus::kOk) << "case " << c;
      ASSERT_EQ(out.position(0, d), ref.position(0, d)) << "row 0 keeps the initial state";
      ASSERT_EQ(out.velocity(0, d), 0.0);
      ASSERT_LE(limit_ratio(out, d, V, A, J), 1 + 1e-6) << "case " << c << " joint " << d;
    }
  }
}

// Settle mode resamples the compressed run with the run's own plans; the result must be what
// running the whole extended run first and resampling it afterwards (a second plan per row,
// step_towards) gives, bit for bit.
TEST_F(JerkFilterTest, SettleResamplingEqualsResamplingAStoredRun) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 43);
  Rng rng(seed);
  for (int c = 0; c < test_repeat(20); ++c) {
    const int64_t H = rng.uniform_int(2, 60), D = rng.uniform_int(1, 4), E = rng.uniform_int(1, 20);
    const double dt = rng.uniform(0.005, 0.1);
    const double V = rng.uniform(0.3, 5), A = rng.uniform(1, 20), J = rng.uniform(2, 80);
    auto pp =
        build(fmt::format("{{type: JerkLimitedFilter, mode: settle, settle_steps: {}, max_velocity: [{}], "
                          "max_acceleration: [{}], max_jerk: [{}]}}",
                          E, V, A, J),
              H, D);
    const Trajectory ref = random_reference(&rng, H, D, 0, dt, 1.0, 0.05);
    Trajectory out;
    ASSERT_EQ(pp->process(ref, &out).num_fallbacks, 0) << "case " << c;
    const int L = static_cast<int>(H);
    const double k = static_cast<double>(L - 1 + E) / static_cast<double>(L - 1);
    const KinematicLimits slow{V / k, A / (k * k), J / (k * k * k)};
    for (int64_t d = 0; d < D; ++d) {
      auto target = [&](int i) { return ref.position(std::min(i, L - 1), d); };
      std::vector<JointState> run(L + E);
      run[0] = {ref.position(0, d), 0.0, 0.0};
      for (int i = 1; i < L + E; ++i) {
        run[i] = run[i - 1];
        step_towards(&run[i], target(i), dt, slow);
      }
      for (int i = 1; i < L; ++i) {
        const double tau = i * k;
        int step = static_cast<int>(std::floor(tau + 1e-12));
        double frac = tau - step;
        if (step >= L + E - 1) {
          step = L + E - 1;
          frac = 0;
        }
        JointState s = run[step];
        if (frac > 1e-12) step_towards(&s, target(step + 1), frac * dt, slow);
        ASSERT_EQ(out.position(i, d), s.position) << "case " << c << " joint " << d << " row " << i;
        ASSERT_EQ(out.velocity(i, d), s.velocity * k) << "case " << c << " joint " << d << " row " << i;
        ASSERT_EQ(out.acceleration(i, d), s.acceleration * k * k)
            << "case " << c << " joint " << d << " row " << i;
      }
    }
  }
}

TEST_F(JerkFilterTest, ConstantTargetIsReachedAndHeld) {
  const int64_t H = 100;
  Trajectory ref = Trajectory::zeros(H, 1, 0, 0.02, false);
  for (int64_t r = 1; r < H; ++r) ref.positions[r] = 0.5;
  Trajectory out;
  build("{type: JerkLimitedFilter, max_velocity: [2.0], max_acceleration: [8.0], max_jerk: [40.0]}", H, 1)
      ->process(ref, &out);
  EXPECT_EQ(out.positions[H - 1], 0.5);
  EXPECT_EQ(out.velocities[H - 1], 0.0);
  // Monotone approach: never overshoots a rest target from rest.
  for (int64_t r = 1; r < H; ++r) EXPECT_LE(out.positions[r], 0.5 + 1e-12);
}

TEST_F(JerkFilterTest, SettleModeComesToRestWhereTrackingDoesNot) {
  const int64_t H = 30;
  const double dt = 0.05;
  Trajectory ref = Trajectory::zeros(H, 1, 0, dt, false);
  for (int64_t r = 0; r < H; ++r) ref.positions[r] = 0.02 * r;  // 0.4 rad/s, 0.6 after compression
  const std::string limits = "max_velocity: [1.0], max_acceleration: [4.0], max_jerk: [30.0]";
  Trajectory tracking, settle;
  build("{type: JerkLimitedFilter, mode: tracking, " + limits + "}", H, 1)->process(ref, &tracking);
  // Keep the processor alive: the report belongs to it.
  auto settle_pp = build("{type: JerkLimitedFilter, mode: settle, settle_steps: 15, " + limits + "}", H, 1);
  const PostProcessReport& report = settle_pp->process(ref, &settle);
  EXPECT_TRUE(report.settled) << report.summary();
  EXPECT_NEAR(settle.positions[H - 1], ref.positions[H - 1], 1e-9);
  EXPECT_EQ(settle.velocities[H - 1], 0.0);
  EXPECT_GT(std::fabs(tracking.positions[H - 1] - ref.positions[H - 1]), 1e-3);
  EXPECT_LE(limit_ratio(settle, 0, 1.0, 4.0, 30.0), 1 + 1e-9);
}

TEST_F(JerkFilterTest, InadmissibleStartIsReportedNotHidden) {
  // Initial velocity above the limit (e.g. limits lowered between chunks): reported per joint.
  Trajectory ref = Trajectory::zeros(10, 1, 0, 0.05, true);
  ref.velocities[0] = 3.0;
  auto pp = build("{type: JerkLimitedFilter, max_velocity: [1.0]}", 10, 1);
  Trajectory out;
  const PostProcessReport& report = pp->process(ref, &out);
  EXPECT_EQ(report.joints[0].status, JointStatus::kInadmissibleStart);
  EXPECT_GT(report.joints[0].max_limit_ratio, 1.0);
}

TEST_F(JerkFilterTest, InvalidSettleStepsFail) {
  FLUXVLA_EXPECT_THROW_WITH(build("{type: JerkLimitedFilter, settle_steps: -2}", 10, 2), ConfigError,
                            "inference.postprocess.settle_steps = -2");
}

}  // namespace
}  // namespace fluxvla::postprocess
