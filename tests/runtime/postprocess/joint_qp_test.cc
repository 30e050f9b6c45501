#include "fluxvla/runtime/postprocess/joint_qp.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <vector>

#include "fluxvla/core/rng.h"
#include "test_support.h"
#include "test_util.h"

namespace fluxvla::postprocess {
namespace {

using testing::test_repeat;

class JointQpTest : public fluxvla::testing::FluxvlaTest {};

// Objective of joint_qp.h in physical units.
double objective(const JointQp& qp, const std::vector<double>& r, const MpcWeights& w) {
  const int H = qp.horizon();
  const double dt = qp.dt();
  double f = 0;
  for (int t = 0; t < H; ++t) {
    f += w.tracking * std::pow(qp.q()[t] - r[t], 2);
    f += w.regularization * (std::pow(qp.v()[t], 2) + std::pow(dt * qp.a()[t], 2));
    if (t + 1 < H) f += w.regularization * std::pow(dt * qp.j()[t], 2);
  }
  f += w.terminal * std::pow(qp.q()[H - 1] - r[H - 1], 2) + w.stop * std::pow(qp.v()[H - 1], 2);
  return f;
}

// Independent reference for the case without active limits: condense the dynamics
// (q, v, a affine in the jerk sequence) and solve the normal equations with Eigen.
Eigen::VectorXd unconstrained_q(int H, double dt, const MpcWeights& w, const JointState& x0,
                                const std::vector<double>& r) {
  const int n = H - 1;
  // Columns: response of (q, v, a) to a unit jerk at step k; plus the free response.
  Eigen::MatrixXd Mq = Eigen::MatrixXd::Zero(H, n), Mv = Mq, Ma = Mq;
  Eigen::VectorXd cq(H), cv(H), ca(H);
  auto simulate = [&](const Eigen::VectorXd& j, const JointState& s0, Eigen::VectorXd* q, Eigen::VectorXd* v,
                      Eigen::VectorXd* a) {
    double qq = s0.position, vv = s0.velocity, aa = s0.acceleration;
    for (int t = 0; t < H; ++t) {
      (*q)[t] = qq;
      (*v)[t] = vv;
      (*a)[t] = aa;
      if (t + 1 == H) break;
      qq += dt * vv;
      vv += dt * aa;
      aa += dt * j[t];
    }
  };
  simulate(Eigen::VectorXd::Zero(n), x0, &cq, &cv, &ca);
  for (int k = 0; k < n; ++k) {
    Eigen::VectorXd e = Eigen::VectorXd::Zero(n), q(H), v(H), a(H);
    e[k] = 1;
    simulate(e, {0, 0, 0}, &q, &v, &a);
    Mq.col(k) = q;
    Mv.col(k) = v;
    Ma.col(k) = a;
  }
  Eigen::VectorXd wq = Eigen::VectorXd::Constant(H, w.tracking),
                  wv = Eigen::VectorXd::Constant(H, w.regularization);
  wq[H - 1] += w.terminal;
  wv[H - 1] += w.stop;
  Eigen::VectorXd rr = Eigen::Map<const Eigen::VectorXd>(r.data(), H);
  Eigen::VectorXd rq = rr;
  rq[H - 1] = (w.tracking * r[H - 1] + w.terminal * r[H - 1]) / wq[H - 1];
  const double wa = w.regularization * dt * dt;
  Eigen::MatrixXd hess = Mq.transpose() * wq.asDiagonal() * Mq + Mv.transpose() * wv.asDiagonal() * Mv +
                         wa * Ma.transpose() * Ma + wa * Eigen::MatrixXd::Identity(n, n);
  Eigen::VectorXd grad = Mq.transpose() * (wq.asDiagonal() * (cq - rq)) +
                         Mv.transpose() * (wv.asDiagonal() * cv) + wa * Ma.transpose() * ca;
  const Eigen::VectorXd j = hess.ldlt().solve(-grad);
  return Mq * j + cq;
}

TEST_F(JointQpTest, MatchesCondensedSolutionWhenNoLimitIsActive) {
  const int H = 30;
  const double dt = 0.05;
  const MpcWeights w{3.0, 1e-3, 0.5, 0.2};
  std::vector<double> r(H);
  for (int t = 0; t < H; ++t) r[t] = 0.3 * std::sin(0.2 * t);
  const JointState x0{0.05, 0.1, -0.2};
  JointQp qp(H, dt, w, {1e3, 1e4, 1e5});
  const QpInfo info = qp.solve(r.data(), x0, -1);
  ASSERT_EQ(info.status, QpStatus::kSolved);
  const Eigen::VectorXd q_ref = unconstrained_q(H, dt, w, x0, r);
  for (int t = 0; t < H; ++t) EXPECT_NEAR(qp.q()[t], q_ref[t], 1e-7) << "t=" << t;
}

TEST_F(JointQpTest, RandomProblemsAreFeasibleAndNoWorseThanAFeasibleAlternative) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 21);
  Rng rng(seed);
  for (int c = 0; c < test_repeat(40); ++c) {
    const int H = static_cast<int>(rng.uniform_int(3, 60));
    const double dt = rng.uniform(0.01, 0.1);
    const KinematicLimits l{rng.uniform(0.3, 5), rng.uniform(1, 20), rng.uniform(2, 60)};
    // Viability box on or off; the objective comparison below needs the same constraint set.
    const MpcWeights w{rng.uniform(0.5, 5), rng.uniform(1e-5, 1e-2), rng.bernoulli(0.5) ? 1.0 : 0.0,
                       rng.bernoulli(0.5) ? 1.0 : 0.0, rng.bernoulli(0.5)};
    std::vector<double> r(H);
    const double amp = rng.uniform(0.05, 2.0), freq = rng.uniform(0.1, 3.0);
    for (int t = 0; t < H; ++t) r[t] = amp * std::sin(freq * t * dt * 6.28) + (t > H / 2 ? amp : 0.0);
    // A start from which the limits can hold (admissible with margin for the time discretization).
    JointState x0;
    do {
      x0 = {r[0], rng.uniform(-0.5, 0.5) * l.max_velocity, rng.uniform(-0.5, 0.5) * l.max_acceleration};
    } while (!is_admissible_start(x0, {0.7 * l.max_velocity, l.max_acceleration, l.max_jerk}) ||
             std::fabs(x0.velocity + x0.acceleration * std::fabs(x0.acceleration) / (2 * l.max_jerk)) +
                     2 * dt * std::fabs(x0.acceleration) >
                 0.7 * l.max_velocity);
    JointQp qp(H, dt, w, l);
    const QpInfo info = qp.solve(r.data(), x0, -1);
    ASSERT_EQ(info.status, QpStatus::kSolved)
        << "case " << c << ": " << to_string(info.status) << " H=" << H << " dt=" << dt
        << " V=" << l.max_velocity << " A=" << l.max_acceleration << " J=" << l.max_jerk << " x0=("
        << x0.velocity << ", " << x0.acceleration << ") it=" << info.iterations
        << " r=" << info.primal_residual << " mu=" << info.complementarity << " stat=" << info.stationarity;
    // Dynamics exact, initial state anchored, limits hold.
    ASSERT_EQ(qp.q()[0], x0.position);
    for (int t = 0; t + 1 < H; ++t) {
      ASSERT_NEAR(qp.q()[t + 1], qp.q()[t] + dt * qp.v()[t], 1e-12);
      ASSERT_NEAR(qp.v()[t + 1], qp.v()[t] + dt * qp.a()[t], 1e-10);
      ASSERT_NEAR(qp.a()[t + 1], qp.a()[t] + dt * qp.j()[t], 1e-9);
      ASSERT_LE(std::fabs(qp.j()[t]), l.max_jerk);
    }
    for (int t = 1; t < H; ++t) {
      ASSERT_LE(std::fabs(qp.v()[t]), l.max_velocity * (1 + 1e-6)) << "case " << c;
      ASSERT_LE(std::fabs(qp.a()[t]), l.max_acceleration * (1 + 1e-6)) << "case " << c;
    }
    if (w.viable_terminal_state && !info.terminal_viability_relaxed) {
      const double eps = 0.01 * std::min(1.0, dt * l.max_jerk / l.max_acceleration);
      ASSERT_LE(std::fabs(qp.a()[H - 1]), eps * l.max_acceleration * (1 + 1e-6)) << "case " << c;
      ASSERT_LE(std::fabs(qp.v()[H - 1]),
                (l.max_velocity - dt * eps * l.max_acceleration) * (1 + 1e-6) + 1e-12);
    }
    const double f = objective(qp, r, w);
    // A feasible alternative: the same problem solved with half the jerk limit cannot be better
    // (its feasible set is a subset; not so with the viability box, whose velocity part widens
    // as J shrinks, so compare only without it).
    JointQp tighter(H, dt, w, {l.max_velocity, l.max_acceleration, l.max_jerk * 0.5});
    const QpInfo tighter_info = tighter.solve(r.data(), x0, -1);
    const bool plain = !w.viable_terminal_state ||
                       (info.terminal_viability_relaxed && tighter_info.terminal_viability_relaxed);
    if (tighter_info.status == QpStatus::kSolved && plain) {
      ASSERT_LE(f, objective(tighter, r, w) * (1 + 1e-7) + 1e-12)
          << "case " << c << " it=" << info.iterations << "/" << tighter_info.iterations
          << " mu=" << info.complementarity << "/" << tighter_info.complementarity
          << " stat=" << info.stationarity << "/" << tighter_info.stationarity
          << " relaxed=" << info.terminal_viability_relaxed;
    }
  }
}

TEST_F(JointQpTest, WarmStartGivesTheSameSolution) {
  const int H = 50;
  const double dt = 1.0 / 30;
  std::vector<double> r(H + 5);
  for (int t = 0; t < H + 5; ++t) r[t] = std::sin(0.3 * t) + (t > 25 ? 0.5 : 0.0);
  JointQp warm(H, dt, {}, {2.0, 8.0, 20.0});
  JointQp cold(H, dt, {}, {2.0, 8.0, 20.0});
  ASSERT_EQ(warm.solve(r.data(), {r[0], 0, 0}, -1).status, QpStatus::kSolved);
  // Next chunk five steps later, started from the previous solution's state there.
  const JointState x5{warm.q()[5], warm.v()[5], warm.a()[5]};
  ASSERT_EQ(warm.solve(r.data() + 5, x5, 5).status, QpStatus::kSolved);
  ASSERT_EQ(cold.solve(r.data() + 5, x5, -1).status, QpStatus::kSolved);
  for (int t = 0; t < H; ++t) EXPECT_NEAR(warm.q()[t], cold.q()[t], 1e-7);
}

TEST_F(JointQpTest, InfeasibleInitialStateIsReported) {
  const int H = 20;
  std::vector<double> r(H, 0.0);
  JointQp qp(H, 0.05, {}, {1.0, 2.0, 5.0});
  // a0 far beyond A + dt * J: no jerk can bring a_1 inside the box.
  const QpInfo info = qp.solve(r.data(), {0, 0, 50.0}, -1);
  EXPECT_EQ(info.status, QpStatus::kPrimalInfeasible) << to_string(info.status);
}

TEST_F(JointQpTest, RandomInfeasibleStartsAreNeverReportedSolved) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 22);
  Rng rng(seed);
  for (int c = 0; c < test_repeat(30); ++c) {
    const int H = static_cast<int>(rng.uniform_int(3, 50));
    const double dt = rng.uniform(0.01, 0.1);
    const KinematicLimits l{rng.uniform(0.3, 5), rng.uniform(1, 20), rng.uniform(2, 60)};
    std::vector<double> r(H, 0.0);
    // Velocity far above the limit with acceleration pushing further: v_1 = v0 + dt a0 > V.
    const double v0 = l.max_velocity * rng.uniform(1.5, 3.0);
    const JointState x0{0, v0, l.max_acceleration};
    JointQp qp(H, dt, {}, l);
    const QpInfo info = qp.solve(r.data(), x0, -1);
    ASSERT_NE(info.status, QpStatus::kSolved) << "case " << c;
  }
}

TEST_F(JointQpTest, NonFiniteInputIsReported) {
  const int H = 10;
  std::vector<double> r(H, 0.0);
  r[4] = std::nan("");
  JointQp qp(H, 0.05, {}, {1.0, 2.0, 5.0});
  EXPECT_EQ(qp.solve(r.data(), {0, 0, 0}, -1).status, QpStatus::kNonFinite);
  r[4] = 0;
  EXPECT_EQ(qp.solve(r.data(), {INFINITY, 0, 0}, -1).status, QpStatus::kNonFinite);
  EXPECT_EQ(qp.solve(r.data(), {0, 0, 0}, -1).status, QpStatus::kSolved);
}

TEST_F(JointQpTest, IterationBudgetExhaustionIsReported) {
  const int H = 50;
  std::vector<double> r(H);
  for (int t = 0; t < H; ++t) r[t] = t > 10 ? 1.0 : 0.0;
  InteriorPointSettings settings;
  settings.max_iterations = 2;
  JointQp qp(H, 0.03, {}, {1.0, 5.0, 20.0}, settings);
  const QpInfo info = qp.solve(r.data(), {0, 0, 0}, -1);
  EXPECT_TRUE(info.status == QpStatus::kMaxIterations || info.status == QpStatus::kPrimalInfeasible);
  EXPECT_EQ(info.iterations, 2);
}

}  // namespace
}  // namespace fluxvla::postprocess
