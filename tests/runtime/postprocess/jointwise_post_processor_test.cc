#include "fluxvla/runtime/postprocess/jointwise_post_processor.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>

#include "test_support.h"
#include "test_util.h"

// Counting allocator for this test binary (STYLE.md 4): counts operator new while enabled.
// GCC cannot see that the replaced operator new pairs with free() below.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
namespace {
std::atomic<bool> g_counting{false};
std::atomic<int64_t> g_allocations{0};
}  // namespace
void* operator new(size_t n) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, size_t) noexcept { std::free(p); }

namespace fluxvla::postprocess {
namespace {

using testing::build;
using testing::limit_ratio;
using testing::random_reference;
using testing::test_repeat;
using testing::test_seed;

class JointwiseTest : public fluxvla::testing::FluxvlaTest,
                      public ::testing::WithParamInterface<const char*> {};

// Two consecutive chunks, the second starting `advance` periods later: stitched prefix equals
// the previous output at those timestamps, and the boundary is continuous within the limits.
void check_stitching(const char* type, uint64_t seed, int cases) {
  SCOPED_TRACE(std::string(type) + " " + fluxvla::testing::seed_trace(seed));
  Rng rng(seed);
  for (int c = 0; c < cases; ++c) {
    const int64_t H = rng.uniform_int(12, 50), D = 3, S = rng.uniform_int(1, 8);
    const double dt = rng.uniform(0.01, 0.05), V = 2.0, A = 10.0, J = 40.0;
    auto pp = build(fmt::format("{{type: {}, stitch_steps: {}, joint_indices: [0, 1], max_velocity: [{}], "
                                "max_acceleration: [{}], max_jerk: [{}]}}",
                                type, S, V, A, J),
                    H, D);
    const Trajectory first = random_reference(&rng, H, D, 10.0, dt);
    // Fractional alignment: the new chunk may start between two rows of the previous one.
    // Largest advance keeps row S-1 of the new chunk inside the previous one (H - S + frac <= H - 1).
    const double advance =
        static_cast<double>(rng.uniform_int(1, H - S - 1)) + (rng.bernoulli(0.5) ? 0.37 : 0.0);
    const Trajectory second = random_reference(&rng, H, D, 10.0 + advance * dt, dt);
    Trajectory out1, out2;
    EXPECT_EQ(pp->process(first, &out1).stitch, StitchOutcome::kNoPrevious);
    const PostProcessReport report = pp->process(second, &out2);
    ASSERT_EQ(report.stitch, StitchOutcome::kStitched) << "case " << c;
    ASSERT_EQ(report.stitch_rows, S);
    for (int64_t d = 0; d < 2; ++d) {
      ASSERT_EQ(report.joints[d].status, JointStatus::kOk) << "case " << c << ": " << report.summary();
      for (int64_t t = 0; t < S; ++t) {
        const SampledState s = sample_linear(out1, d, second.time_at(t));
        ASSERT_NEAR(out2.position(t, d), s.position, 1e-12);
        ASSERT_NEAR(out2.velocity(t, d), s.velocity, 1e-12);
        ASSERT_NEAR(out2.acceleration(t, d), s.acceleration, 1e-12);
      }
      // Across the boundary row S-1 -> S: steps bounded by the limits (continuity).
      const int64_t b = S - 1;
      ASSERT_LE(std::fabs(out2.position(b + 1, d) - out2.position(b, d)), V * dt * (1 + 1e-6));
      ASSERT_LE(std::fabs(out2.velocity(b + 1, d) - out2.velocity(b, d)), A * dt * (1 + 1e-6));
      ASSERT_LE(std::fabs(out2.acceleration(b + 1, d) - out2.acceleration(b, d)), J * dt * (1 + 1e-6));
      ASSERT_LE(limit_ratio(out2, d, V, A, J), 1 + 1e-6) << "case " << c;
    }
    // The discrete channel comes from the new chunk.
    for (int64_t t = 0; t < H; ++t) ASSERT_EQ(out2.position(t, 2), second.position(t, 2));
  }
}

TEST_P(JointwiseTest, StitchedBoundaryIsContinuous) {
  check_stitching(GetParam(), test_seed(51), test_repeat(10));
}

// Regression: seed 1 case 18 stitched a JointMpc chunk onto the last rows of a previous one that
// ended "about to violate" (no constraint past the horizon); the suffix was infeasible and the
// fallback exceeded the limits by 14 %. Fixed by the terminal viability box (joint_qp.h).
TEST_P(JointwiseTest, StitchedBoundaryRegressionSeed1) { check_stitching(GetParam(), 1, 50); }

TEST_P(JointwiseTest, StitchNearTheEndOfAFastPreviousChunkStaysFeasible) {
  // The previous chunk ends at full speed; the next one starts so late that its boundary row is
  // the previous chunk's last row. Its state must still have a feasible continuation (for the
  // MPC: the terminal viability box), so the stitched solve succeeds without fallback.
  const int64_t H = 30, S = 4;
  const double dt = 0.02, V = 1.0, A = 5.0, J = 50.0;
  auto pp = build(fmt::format("{{type: {}, stitch_steps: {}, max_velocity: [{}], max_acceleration: [{}], "
                              "max_jerk: [{}]}}",
                              GetParam(), S, V, A, J),
                  H, 1);
  Trajectory first = Trajectory::zeros(H, 1, 0.0, dt, false), second = first;
  for (int64_t r = 0; r < H; ++r) first.positions[r] = 0.08 * r;  // 4 rad/s: the limit binds
  second.start_time_s = (H - S) * dt;
  for (int64_t r = 0; r < H; ++r) second.positions[r] = 0.08 * (H - S + r);
  Trajectory out1, out2;
  pp->process(first, &out1);
  const PostProcessReport& report = pp->process(second, &out2);
  EXPECT_EQ(report.stitch, StitchOutcome::kStitched);
  EXPECT_EQ(report.num_fallbacks, 0) << report.summary();
  EXPECT_LE(limit_ratio(out2, 0, V, A, J), 1 + 1e-6) << report.summary();
}

TEST_P(JointwiseTest, StitchNeedsCoverage) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 3);
  Rng rng(seed);
  auto pp = build(fmt::format("{{type: {}, stitch_steps: 4}}", GetParam()), 20, 2);
  Trajectory out;
  pp->process(random_reference(&rng, 20, 2, 0.0, 0.05), &out);
  // Starts after the previous one ended (a late chunk): no stitch, reported.
  EXPECT_EQ(pp->process(random_reference(&rng, 20, 2, 5.0, 0.05), &out).stitch, StitchOutcome::kNotCovered);
  // Before the previous start: not covered either.
  EXPECT_EQ(pp->process(random_reference(&rng, 20, 2, 4.0, 0.05), &out).stitch, StitchOutcome::kNotCovered);
  pp->reset();
  EXPECT_EQ(pp->process(random_reference(&rng, 20, 2, 4.1, 0.05), &out).stitch, StitchOutcome::kNoPrevious);
  auto off = build(fmt::format("{{type: {}}}", GetParam()), 20, 2);
  EXPECT_EQ(off->process(random_reference(&rng, 20, 2, 0.0, 0.05), &out).stitch, StitchOutcome::kDisabled);
}

TEST_P(JointwiseTest, NonFiniteReferenceFallsBackToHoldForThatJointOnly) {
  expect_warnings();
  FLUXVLA_TEST_SEED_SCOPE(seed, 4);
  Rng rng(seed);
  auto pp = build(fmt::format("{{type: {}}}", GetParam()), 20, 3);
  Trajectory ref = random_reference(&rng, 20, 3, 0.0, 0.05);
  ref.positions[7 * 3 + 1] = std::nan("");
  Trajectory out;
  const PostProcessReport& report = pp->process(ref, &out);
  EXPECT_EQ(report.joints[0].status, JointStatus::kOk);
  EXPECT_EQ(report.joints[1].status, JointStatus::kNonFiniteInput);
  EXPECT_EQ(report.joints[1].fallback, FallbackKind::kHold);
  EXPECT_EQ(report.num_fallbacks, 1);
  for (int64_t t = 0; t < 20; ++t) {
    EXPECT_TRUE(std::isfinite(out.position(t, 1)));
    EXPECT_NEAR(out.position(t, 1), ref.position(0, 1), 1e-12) << "held at the start position";
  }
  EXPECT_NE(report.summary().find("ch1: non_finite_input -> hold"), std::string::npos) << report.summary();
}

TEST_P(JointwiseTest, WrongLayoutThrowsAndKeepsState) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 6);
  Rng rng(seed);
  auto pp = build(fmt::format("{{type: {}, stitch_steps: 2}}", GetParam()), 20, 2);
  Trajectory out;
  pp->process(random_reference(&rng, 20, 2, 0.0, 0.05), &out);
  FLUXVLA_EXPECT_THROW_WITH(pp->process(random_reference(&rng, 21, 2, 0.1, 0.05), &out), InvalidArgument,
                            "[21, 2]", "horizon 20");
  Trajectory bad = random_reference(&rng, 20, 2, 0.1, 0.05);
  bad.period_s = 0;
  FLUXVLA_EXPECT_THROW_WITH(pp->process(bad, &out), InvalidArgument, "period_s = 0");
  bad = random_reference(&rng, 20, 2, 0.1, 0.05);
  bad.velocities.assign(7, 0.0);
  FLUXVLA_EXPECT_THROW_WITH(pp->process(bad, &out), InvalidArgument, "velocities has 7 values");
  // The stitching state survived the failed calls.
  EXPECT_EQ(pp->process(random_reference(&rng, 20, 2, 0.1, 0.05), &out).stitch, StitchOutcome::kStitched);
}

TEST_P(JointwiseTest, ProcessDoesNotAllocateAfterTheFirstCall) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 8);
  Rng rng(seed);
  for (int threads : {1, 2}) {
    auto pp = build(
        fmt::format("{{type: {}, stitch_steps: 3, num_threads: {}, mode: settle}}", GetParam(), threads), 50,
        12);
    std::vector<Trajectory> refs;
    for (int c = 0; c < 6; ++c) refs.push_back(random_reference(&rng, 50, 12, 0.1 * c, 1.0 / 30));
    Trajectory out;
    pp->process(refs[0], &out);  // sizes `out`, builds lazily-built solvers
    pp->process(refs[1], &out);  // first stitched call builds the stitched solvers
    g_allocations = 0;
    g_counting = true;
    for (int c = 2; c < 6; ++c) pp->process(refs[c], &out);
    g_counting = false;
    EXPECT_EQ(g_allocations.load(), 0) << GetParam() << " threads=" << threads;
  }
}

INSTANTIATE_TEST_SUITE_P(Backends, JointwiseTest, ::testing::Values("JointMpc", "JerkLimitedFilter"));

class FallbackTest : public fluxvla::testing::FluxvlaTest {};

TEST_F(FallbackTest, InfeasibleStartFallsBackToTheClampedReference) {
  // Initial acceleration far above the limit: the MPC is infeasible; the fallback is the
  // jerk-limited generator (it cannot undo the start either, but it is reported and finite).
  Trajectory ref = Trajectory::zeros(20, 1, 0, 0.05, true);
  ref.accelerations[0] = 100.0;
  for (int64_t r = 0; r < 20; ++r) ref.positions[r] = 0.1;
  auto pp = build("{type: JointMpc, max_acceleration: [2.0]}", 20, 1);
  Trajectory out;
  const PostProcessReport& report = pp->process(ref, &out);
  EXPECT_EQ(report.joints[0].status, JointStatus::kInfeasible) << report.summary();
  EXPECT_EQ(report.joints[0].fallback, FallbackKind::kClampedReference);
  EXPECT_EQ(report.num_fallbacks, 1);
  for (double q : out.positions) EXPECT_TRUE(std::isfinite(q));
  auto hold = build("{type: JointMpc, max_acceleration: [2.0], fallback: hold}", 20, 1);
  EXPECT_EQ(hold->process(ref, &out).joints[0].fallback, FallbackKind::kHold);
}

TEST_F(FallbackTest, SolverBudgetExhaustionFallsBack) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 12);
  Rng rng(seed);
  auto pp = build("{type: JointMpc, max_iterations: 1}", 30, 2);
  Trajectory out;
  const PostProcessReport& report = pp->process(random_reference(&rng, 30, 2, 0, 0.03), &out);
  EXPECT_EQ(report.num_fallbacks, 2) << report.summary();
  for (int64_t d = 0; d < 2; ++d) {
    EXPECT_NE(report.joints[d].fallback, FallbackKind::kNone);
    EXPECT_LE(limit_ratio(out, d, 5, 20, 20), 1 + 1e-6) << "the fallback respects the limits";
  }
}

}  // namespace
}  // namespace fluxvla::postprocess
