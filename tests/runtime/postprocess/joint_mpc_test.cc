#include "fluxvla/runtime/postprocess/joint_mpc.h"

#include <gtest/gtest.h>

#include <cmath>

#include "test_support.h"
#include "test_util.h"

namespace fluxvla::postprocess {
namespace {

using testing::build;
using testing::limit_ratio;
using testing::random_reference;
using testing::test_repeat;

class JointMpcTest : public fluxvla::testing::FluxvlaTest {};

TEST_F(JointMpcTest, RandomReferencesNeverViolateLimitsAndKeepLayout) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 31);
  Rng rng(seed);
  for (int c = 0; c < test_repeat(12); ++c) {
    const int64_t H = rng.uniform_int(5, 60), D = rng.uniform_int(2, 8);
    const double dt = rng.uniform(0.01, 0.08);
    const double V = rng.uniform(0.5, 5), A = rng.uniform(2, 20), J = rng.uniform(5, 60);
    const bool settle = rng.bernoulli(0.5);
    // The last channel is a gripper (discrete): not in joint_indices.
    std::string indices;
    for (int64_t d = 0; d + 1 < D; ++d) indices += (d ? ", " : "") + std::to_string(d);
    auto pp = build(fmt::format("{{type: JointMpc, mode: {}, joint_indices: [{}], max_velocity: [{}], "
                                "max_acceleration: [{}], max_jerk: [{}], num_threads: {}}}",
                                settle ? "settle" : "tracking", indices, V, A, J, 1 + c % 2),
                    H, D);
    Trajectory ref = random_reference(&rng, H, D, rng.uniform(0, 100), dt);
    for (int64_t r = 0; r < H; ++r) ref.positions[r * D + D - 1] = (r / 7) % 2 ? 1.0 : 0.0;  // gripper
    Trajectory out;
    const PostProcessReport& report = pp->process(ref, &out);
    ASSERT_EQ(out.horizon, H);
    ASSERT_EQ(out.dim, D);
    ASSERT_EQ(out.start_time_s, ref.start_time_s);
    ASSERT_EQ(out.period_s, ref.period_s);
    ASSERT_EQ(report.joints.size(), static_cast<size_t>(D - 1));
    for (int64_t r = 0; r < H; ++r)
      ASSERT_EQ(out.position(r, D - 1), ref.position(r, D - 1)) << "gripper row " << r;
    for (int64_t d = 0; d + 1 < D; ++d) {
      // The start (reference row 0 at rest) is admissible, so the MPC itself must succeed.
      ASSERT_EQ(report.joints[d].status, JointStatus::kOk)
          << "case " << c << " joint " << d << ": " << report.summary();
      ASSERT_EQ(out.position(0, d), ref.position(0, d));
      ASSERT_LE(limit_ratio(out, d, V, A, J), 1 + 1e-6) << "case " << c << " joint " << d;
    }
  }
}

TEST_F(JointMpcTest, TracksAFeasibleReferenceClosely) {
  // A slow sinusoid well inside the limits, starting on its own state: tracked to ~1e-3.
  const int64_t H = 50;
  const double dt = 0.02;
  Trajectory ref = Trajectory::zeros(H, 1, 0, dt, true);
  for (int64_t r = 0; r < H; ++r) {
    const double t = r * dt;
    ref.positions[r] = 0.2 * std::sin(2 * t);
    ref.velocities[r] = 0.4 * std::cos(2 * t);
    ref.accelerations[r] = -0.8 * std::sin(2 * t);
  }
  auto pp = build("{type: JointMpc}", H, 1);
  Trajectory out;
  ASSERT_TRUE(pp->process(ref, &out).ok());
  for (int64_t r = 0; r < H; ++r) EXPECT_NEAR(out.positions[r], ref.positions[r], 2e-3) << r;
}

TEST_F(JointMpcTest, SettleModeComesCloserToRestThanTracking) {
  const int64_t H = 40;
  const double dt = 0.05;
  Trajectory ref = Trajectory::zeros(H, 1, 0, dt, false);
  for (int64_t r = 0; r < H; ++r) ref.positions[r] = 0.05 * r;  // still moving at the end
  Trajectory tracking_out, settle_out;
  build("{type: JointMpc, mode: tracking}", H, 1)->process(ref, &tracking_out);
  build("{type: JointMpc, mode: settle, stop_weight: 50.0}", H, 1)->process(ref, &settle_out);
  EXPECT_LT(std::fabs(settle_out.velocities[H - 1]), 0.5 * std::fabs(tracking_out.velocities[H - 1]));
}

TEST_F(JointMpcTest, SerialAndParallelGiveIdenticalResults) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 5);
  Rng rng(seed);
  const Trajectory ref = random_reference(&rng, 50, 12, 0, 1.0 / 30);
  Trajectory serial, parallel;
  build("{type: JointMpc, num_threads: 1}", 50, 12)->process(ref, &serial);
  build("{type: JointMpc, num_threads: 2}", 50, 12)->process(ref, &parallel);
  EXPECT_EQ(serial.positions, parallel.positions);
  EXPECT_EQ(serial.accelerations, parallel.accelerations);
}

TEST_F(JointMpcTest, DefaultsFollowTheModeAndTheOriginal) {
  auto tracking = build("{type: JointMpc}", 10, 2);
  auto settle = build("{type: JointMpc, mode: settle}", 10, 2);
  const auto& t = dynamic_cast<const JointMpc&>(*tracking).options();
  const auto& s = dynamic_cast<const JointMpc&>(*settle).options();
  EXPECT_EQ(t.weights().tracking, 3.0);
  EXPECT_EQ(t.weights().regularization, 1e-4);
  EXPECT_EQ(t.weights().terminal, 0.0);
  EXPECT_EQ(t.weights().stop, 0.0);
  EXPECT_EQ(s.weights().terminal, 1.0);
  EXPECT_EQ(s.weights().stop, 1.0);
  EXPECT_EQ(t.max_velocity, std::vector<double>{5.0});
  EXPECT_EQ(t.max_acceleration, std::vector<double>{20.0});
  EXPECT_EQ(t.max_jerk, std::vector<double>{20.0});
}

TEST_F(JointMpcTest, InvalidWeightsFailAtConstructionWithThePath) {
  FLUXVLA_EXPECT_THROW_WITH(build("{type: JointMpc, tracking_weight: 0}", 10, 2), ConfigError,
                            "inference.postprocess.tracking_weight = 0: must be > 0");
  FLUXVLA_EXPECT_THROW_WITH(build("{type: JointMpc, regularization: -1e-4}", 10, 2), ConfigError,
                            "inference.postprocess.regularization");
  FLUXVLA_EXPECT_THROW_WITH(build("{type: JointMpc, stop_weight: -1}", 10, 2), ConfigError,
                            "inference.postprocess.stop_weight = -1: must be >= 0");
  FLUXVLA_EXPECT_THROW_WITH(build("{type: JointMpc, max_iterations: 0}", 10, 2), ConfigError,
                            "inference.postprocess.max_iterations");
  FLUXVLA_EXPECT_THROW_WITH(build("{type: JointMpc, period_s: 0.0}", 10, 2), ConfigError,
                            "inference.postprocess.period_s");
}

TEST_F(JointMpcTest, UnreachableTerminalViabilityIsRelaxedAndReported) {
  // A large initial acceleration that a short horizon cannot brake to ~0: the viability box is
  // out of reach; the joint is solved without it (no fallback) and the report says so.
  const int64_t H = 6;
  Trajectory ref = Trajectory::zeros(H, 1, 0, 0.02, true);
  ref.accelerations[0] = 15.0;
  auto pp = build("{type: JointMpc, max_acceleration: [20.0], max_jerk: [20.0]}", H, 1);
  Trajectory out;
  const PostProcessReport& report = pp->process(ref, &out);
  EXPECT_EQ(report.joints[0].status, JointStatus::kOk) << report.summary();
  EXPECT_TRUE(report.joints[0].terminal_viability_relaxed);
  EXPECT_NE(report.summary().find("terminal viability relaxed"), std::string::npos);
  auto reachable = build("{type: JointMpc}", 40, 1);
  Trajectory ref2 = Trajectory::zeros(40, 1, 0, 0.02, false);
  EXPECT_FALSE(reachable->process(ref2, &out).joints[0].terminal_viability_relaxed);
}

TEST_F(JointMpcTest, PeriodChangeRebuildsTheSolver) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 9);
  Rng rng(seed);
  auto pp = build("{type: JointMpc, period_s: 0.05}", 20, 2);
  Trajectory out;
  const Trajectory a = random_reference(&rng, 20, 2, 0, 0.05, 0.1);
  const Trajectory b = random_reference(&rng, 20, 2, 0, 0.02, 0.1);
  EXPECT_TRUE(pp->process(a, &out).ok());
  EXPECT_TRUE(pp->process(b, &out).ok());
  EXPECT_DOUBLE_EQ(out.period_s, 0.02);
  EXPECT_LE(limit_ratio(out, 0, 5, 20, 20), 1 + 1e-6);
  // The second chunk was solved with a 0.02 s solver: bit-identical to a processor that only ever
  // saw that period, and different from what the 0.05 s solver gives on the same positions.
  Trajectory fresh_out, stale_out;
  EXPECT_TRUE(build("{type: JointMpc, period_s: 0.02}", 20, 2)->process(b, &fresh_out).ok());
  EXPECT_EQ(out.positions, fresh_out.positions);
  EXPECT_EQ(out.velocities, fresh_out.velocities);
  Trajectory b_at_old_period = b;
  b_at_old_period.period_s = 0.05;
  build("{type: JointMpc, period_s: 0.05}", 20, 2)->process(b_at_old_period, &stale_out);
  EXPECT_NE(out.positions, stale_out.positions);
}

}  // namespace
}  // namespace fluxvla::postprocess
