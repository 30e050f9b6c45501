#include "fluxvla/core/rng.h"

#include <cmath>
#include <set>

#include "test_support.h"

namespace fluxvla {
namespace {

class RngTest : public testing::FluxvlaTest {};

TEST_F(RngTest, SameSeedSameSequenceDifferentSeedDifferent) {
  Rng a(42), b(42), c(43);
  for (int i = 0; i < 100; ++i) {
    const uint64_t x = a.next_u64();
    EXPECT_EQ(x, b.next_u64());
    EXPECT_NE(x, c.next_u64());
  }
}

TEST_F(RngTest, FixedReferenceValuesNeverChange) {
  // Pinned outputs of xoshiro256** seeded by SplitMix64(0), recomputed independently from the
  // published reference algorithm (Blackman & Vigna) in Python. Data order and augmentation of
  // saved runs depend on them. If this test
  // fails, the generator changed and resumed runs would no longer reproduce.
  Rng rng(0);
  EXPECT_EQ(rng.next_u64(), 0x99ec5f36cb75f2b4ull);
  EXPECT_EQ(rng.next_u64(), 0xbf6e1f784956452aull);
}

TEST_F(RngTest, ForksAreIndependentOfParentUseAndOfEachOther) {
  Rng parent(7);
  const Rng untouched(7);
  for (int i = 0; i < 10; ++i) parent.next_u64();
  Rng f1 = parent.fork(3), f2 = untouched.fork(3);
  EXPECT_EQ(f1.next_u64(), f2.next_u64());
  EXPECT_NE(Rng(7).fork(1).next_u64(), Rng(7).fork(2).next_u64());
  EXPECT_NE(Rng(7).fork(1).fork(2).next_u64(), Rng(7).fork(2).fork(1).next_u64());
}

TEST_F(RngTest, UniformAndNormalMoments) {
  Rng rng(123);
  const int n = 200000;
  double sum = 0, sum2 = 0, nsum = 0, nsum2 = 0;
  for (int i = 0; i < n; ++i) {
    const double u = rng.uniform();
    ASSERT_GE(u, 0.0);
    ASSERT_LT(u, 1.0);
    sum += u;
    sum2 += u * u;
    const double z = rng.normal();
    nsum += z;
    nsum2 += z * z;
  }
  // Tolerances are ~6 standard errors: a correct generator essentially never fails them.
  EXPECT_NEAR(sum / n, 0.5, 6 * std::sqrt(1.0 / 12 / n));
  EXPECT_NEAR(sum2 / n - std::pow(sum / n, 2), 1.0 / 12, 0.003);
  EXPECT_NEAR(nsum / n, 0.0, 6 / std::sqrt(n));
  EXPECT_NEAR(nsum2 / n, 1.0, 0.02);
}

TEST_F(RngTest, UniformIntCoversRangeInclusiveWithoutBias) {
  Rng rng(5);
  std::vector<int> counts(7, 0);
  const int n = 70000;
  for (int i = 0; i < n; ++i) {
    const int64_t v = rng.uniform_int(-3, 3);
    ASSERT_GE(v, -3);
    ASSERT_LE(v, 3);
    ++counts[v + 3];
  }
  for (int c : counts) EXPECT_NEAR(c, n / 7.0, 6 * std::sqrt(n / 7.0));
  EXPECT_EQ(rng.uniform_int(4, 4), 4);
  FLUXVLA_EXPECT_THROW_WITH(rng.uniform_int(2, 1), InvalidArgument, "low 2 > high 1");
}

TEST_F(RngTest, StateRestoreContinuesTheSequence) {
  Rng rng(9);
  rng.next_u64();
  const Rng::State saved = rng.state();
  const uint64_t expected = rng.next_u64();
  Rng restored(0);
  restored.set_state(saved);
  EXPECT_EQ(restored.next_u64(), expected);
}

}  // namespace
}  // namespace fluxvla
