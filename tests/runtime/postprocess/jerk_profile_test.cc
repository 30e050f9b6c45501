#include "fluxvla/runtime/postprocess/jerk_profile.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "fluxvla/core/rng.h"
#include "test_support.h"
#include "test_util.h"

namespace fluxvla::postprocess {
namespace {

using testing::test_repeat;

class JerkProfileTest : public fluxvla::testing::FluxvlaTest {};

TEST_F(JerkProfileTest, RestToRestJerkLimitedMatchesClosedForm) {
  // Only the jerk limit active: T = (32 d / J)^(1/3).
  const KinematicLimits l{100.0, 100.0, 8.0};
  JerkProfile p;
  ASSERT_EQ(plan_to_rest({0, 0, 0}, 0.5, l, &p), ProfileStatus::kOk);
  EXPECT_NEAR(p.duration_s(), std::cbrt(32 * 0.5 / 8.0), 1e-9);
  EXPECT_NEAR(p.end().position, 0.5, 1e-12);
}

TEST_F(JerkProfileTest, RestToRestAllLimitsMatchesClosedForm) {
  // Velocity and acceleration limits reached: T = d/V + V/A + A/J.
  const KinematicLimits l{1.0, 2.0, 10.0};
  JerkProfile p;
  ASSERT_EQ(plan_to_rest({1.0, 0, 0}, -4.0, l, &p), ProfileStatus::kOk);
  EXPECT_NEAR(p.duration_s(), 5.0 / 1.0 + 1.0 / 2.0 + 2.0 / 10.0, 1e-9);
  EXPECT_NEAR(p.end().position, -4.0, 1e-12);
}

TEST_F(JerkProfileTest, AlreadyAtTargetIsEmpty) {
  JerkProfile p;
  ASSERT_EQ(plan_to_rest({0.3, 0, 0}, 0.3, {1, 1, 1}, &p), ProfileStatus::kOk);
  EXPECT_NEAR(p.duration_s(), 0.0, 1e-12);
}

TEST_F(JerkProfileTest, RandomStartsReachTargetWithinLimits) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 11);
  Rng rng(seed);
  for (int c = 0; c < test_repeat(400); ++c) {
    const KinematicLimits l{rng.uniform(0.2, 6), rng.uniform(0.5, 30), rng.uniform(1, 80)};
    JointState s;
    do {
      s = {rng.uniform(-2, 2), rng.uniform(-l.max_velocity, l.max_velocity),
           rng.uniform(-l.max_acceleration, l.max_acceleration)};
    } while (!is_admissible_start(s, l));
    const double target = rng.uniform(-2, 2);
    JerkProfile p;
    ASSERT_EQ(plan_to_rest(s, target, l, &p), ProfileStatus::kOk) << "case " << c;
    const JointState e = p.end();
    ASSERT_NEAR(e.position, target, 1e-9) << "case " << c;
    ASSERT_NEAR(e.velocity, 0, 1e-9) << "case " << c;
    ASSERT_NEAR(e.acceleration, 0, 1e-9) << "case " << c;
    for (int i = 0; i < p.num_phases; ++i) {
      ASSERT_GE(p.phases[i].duration_s, 0);
      ASSERT_LE(std::fabs(p.phases[i].jerk), l.max_jerk * (1 + 1e-12));
    }
    const double T = p.duration_s();
    for (int k = 0; k <= 400; ++k) {
      const JointState x = p.at(T * k / 400.0);
      ASSERT_LE(std::fabs(x.velocity), l.max_velocity * (1 + 1e-9)) << "case " << c << " t=" << T * k / 400.0;
      ASSERT_LE(std::fabs(x.acceleration), l.max_acceleration * (1 + 1e-9)) << "case " << c;
    }
  }
}

// plan_to_rest (closed-form selection) against plan_to_rest_by_search (sampling both families
// over their whole ranges): same duration, the profile ends at the target at rest with valid
// phases. `worst` keeps the largest relative duration difference and end error seen.
void expect_matches_search(const JointState& s, double target, const KinematicLimits& l,
                           const std::string& context, double worst[2]) {
  JerkProfile fast, search;
  ASSERT_EQ(plan_to_rest(s, target, l, &fast), ProfileStatus::kOk) << context;
  ASSERT_EQ(plan_to_rest_by_search(s, target, l, &search), ProfileStatus::kOk) << context;
  const double tf = fast.duration_s(), ts = search.duration_s();
  const double ratio = std::fabs(tf - ts) / std::max(ts, 1e-9);
  const JointState e = fast.end();
  const double end_err =
      std::max({std::fabs(e.position - target), std::fabs(e.velocity), std::fabs(e.acceleration)});
  worst[0] = std::max(worst[0], ratio);
  worst[1] = std::max(worst[1], end_err);
  ASSERT_LE(ratio, 1e-9) << context << ": start " << s.position << " " << s.velocity << " " << s.acceleration
                         << " target " << target << " limits " << l.max_velocity << " " << l.max_acceleration
                         << " " << l.max_jerk << ": " << tf << " s vs " << ts << " s";
  ASSERT_LE(end_err, 1e-9) << context;
  for (int i = 0; i < fast.num_phases; ++i) {
    ASSERT_GT(fast.phases[i].duration_s, 0) << context;
    ASSERT_LE(std::fabs(fast.phases[i].jerk), l.max_jerk) << context;
  }
}

TEST_F(JerkProfileTest, ClosedFormSelectionMatchesSearch) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 13);
  Rng rng(seed);
  double worst[2] = {0, 0};
  for (int c = 0; c < test_repeat(20000); ++c) {
    const KinematicLimits l{rng.uniform(0.2, 6), rng.uniform(0.5, 30), rng.uniform(1, 80)};
    JointState s;
    do {
      s = {rng.uniform(-2, 2), rng.uniform(-l.max_velocity, l.max_velocity),
           rng.uniform(-l.max_acceleration, l.max_acceleration)};
      // Some cases without acceleration or velocity (the ends of the selection's segments).
      if (c % 3 == 1) s.acceleration = 0;
      if (c % 9 == 2) s.velocity = 0;
    } while (!is_admissible_start(s, l));
    // Mostly nearby targets (the filter's), some far ones (holds at A, cruise at V).
    const double target = s.position + (c % 4 == 0 ? rng.uniform(-20, 20) : rng.uniform(-2, 2));
    expect_matches_search(s, target, l, "case " + std::to_string(c), worst);
  }
  std::printf("closed form vs search: max duration diff %.3g relative, max end error %.3g\n", worst[0],
              worst[1]);
}

TEST_F(JerkProfileTest, ClosedFormSelectionMatchesSearchOnLimitsAndSegmentEnds) {
  const KinematicLimits l{1.5, 4.0, 10.0};
  const double V = 1.5, A = 4.0, J = 10.0;
  const JointState starts[] = {
      {0, 0, 0},
      {0, V, 0},                          // cruising at the velocity limit
      {0, -V, 0},                         //
      {0, 0, A},                          // at the acceleration limit
      {0, 0.3, -A},                       //
      {0, V - 2.0 * 2.0 / (2 * J), 2.0},  // v + a|a|/2J exactly at V
      {0, -1.0, 2.0},                     // braking
      {0, 1.0, -2.0},                     //
  };
  double worst[2] = {0, 0};
  int c = 0;
  for (const JointState& s : starts) {
    JerkProfile stop;
    plan_stop(s, l, &stop);
    const double at_stop = stop.end().position;
    for (double target : {0.0, 1e-9, -1e-9, 0.05, -0.05, 0.5, -0.5, 3.0, -3.0, 50.0, -50.0, at_stop,
                          at_stop + 1e-9, at_stop - 1e-9, at_stop + 1e-3, at_stop - 1e-3}) {
      expect_matches_search(s, target, l, "structured case " + std::to_string(c++), worst);
    }
  }
}

TEST_F(JerkProfileTest, StepTowardsLandsExactlyAndRespectsLimits) {
  const KinematicLimits l{1.0, 4.0, 20.0};
  JointState s{0, 0.5, -1.0};
  const double dt = 0.01;
  int steps = 0;
  while (!(s.position == 1.0 && s.velocity == 0 && s.acceleration == 0) && steps < 10000) {
    const double a_prev = s.acceleration;
    step_towards(&s, 1.0, dt, l);
    ASSERT_LE(std::fabs(s.velocity), 1.0 + 1e-9);
    ASSERT_LE(std::fabs(s.acceleration), 4.0 + 1e-9);
    ASSERT_LE(std::fabs(s.acceleration - a_prev) / dt, 20.0 * (1 + 1e-9));
    ++steps;
  }
  ASSERT_LT(steps, 10000);
  JerkProfile p;
  plan_to_rest({0, 0.5, -1.0}, 1.0, l, &p);
  // Stepping follows the plan: it arrives within one step of the planned duration.
  EXPECT_NEAR(steps * dt, p.duration_s(), dt + 1e-9);
}

TEST_F(JerkProfileTest, StopBrakesToRest) {
  const KinematicLimits l{2.0, 5.0, 30.0};
  JerkProfile p;
  plan_stop({0.2, 1.5, 2.0}, l, &p);
  const JointState e = p.end();
  EXPECT_NEAR(e.velocity, 0, 1e-12);
  EXPECT_NEAR(e.acceleration, 0, 1e-12);
}

TEST_F(JerkProfileTest, BadInputsAreReported) {
  JerkProfile p;
  EXPECT_EQ(plan_to_rest({std::nan(""), 0, 0}, 1.0, {1, 1, 1}, &p), ProfileStatus::kNonFinite);
  EXPECT_EQ(plan_to_rest({0, 0, 0}, INFINITY, {1, 1, 1}, &p), ProfileStatus::kNonFinite);
  // |a| above the limit, or a velocity that must overshoot: reported, still a usable profile.
  EXPECT_EQ(plan_to_rest({0, 0, 3.0}, 1.0, {1, 1, 1}, &p), ProfileStatus::kInadmissibleStart);
  EXPECT_FALSE(is_admissible_start({0, 0.9, 1.0}, {1, 2, 1}));
  EXPECT_TRUE(is_admissible_start({0, 0.4, 1.0}, {1, 2, 1}));
  EXPECT_STREQ(to_string(ProfileStatus::kInadmissibleStart), "inadmissible_start");
}

}  // namespace
}  // namespace fluxvla::postprocess
