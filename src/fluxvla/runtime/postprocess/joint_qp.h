// JointQp: the MPC quadratic program of one joint over one horizon, and its in-house solver.
//
// Problem (physical units; t = 0..H-1, jerk j_t for t = 0..H-2, dt = period in seconds):
//   minimize   w_trk  sum_t (q_t - r_t)^2
//            + lambda sum_t (v_t^2 + (dt a_t)^2) + lambda sum_{t<H-1} (dt j_t)^2
//            + w_term (q_{H-1} - r_{H-1})^2 + w_stop v_{H-1}^2
//   subject to q_{t+1} = q_t + dt v_t,  v_{t+1} = v_t + dt a_t,  a_{t+1} = a_t + dt j_t
//              (q_0, v_0, a_0) = the anchored initial state
//              |v_t| <= V, |a_t| <= A for t >= 1;  |j_t| <= J for t = 0..H-2
//              (optional, default on) terminal viability box on v_{H-1}, a_{H-1} (MpcWeights)
// q in rad, v in rad/s, a in rad/s^2, j in rad/s^3, r the reference positions [H].
// The regularization follows the original (z = (v, a dt, j dt)) except that it leaves q out:
// penalising absolute positions would bias every joint towards 0 by about lambda/w_trk * |q|.
// lambda > 0 and w_trk > 0 make the problem strictly convex (a unique solution OSQP must match).
//
// Solver: a primal-dual interior point method (Mehrotra predictor-corrector, infeasible start
// for the box constraints) whose Newton systems are solved by a Riccati recursion over the
// stages: the iterate always satisfies the dynamics exactly, each iteration is one O(H)
// backward/forward pass (state (q, v/V, a/A), input j/J, boxes normalised to [-1, 1]). Why not
// ADMM with a cached KKT factorization (OSQP's method): on this problem the jerk-to-position map
// is a triple integration, the QP is badly conditioned, and ADMM needed thousands of iterations
// (OSQP itself often 10^4-10^5) to reach 1e-4; measurements in docs/postprocessing.md. What is
// cached across calls: the normalised problem, all buffers, and the previous solution, which
// warm-starts the primal iterate (shifted by the number of steps the new chunk starts later).
// After convergence the jerk is clipped to its box and the dynamics rolled out from the initial
// state, so the returned trajectory satisfies the dynamics and the jerk limit exactly, and v/a
// limits up to the solver tolerance.
//
// Real-time: the constructor allocates every buffer; solve() does not allocate.
// Thread-safety: one JointQp per thread at a time (JointMpc owns one per joint and horizon).
#pragma once

#include <cstdint>
#include <vector>

#include "fluxvla/runtime/postprocess/jerk_profile.h"

namespace fluxvla::postprocess {

struct MpcWeights {
  double tracking = 3.0;         // w_trk, > 0
  double regularization = 1e-4;  // lambda, > 0
  double terminal = 0.0;         // w_term, >= 0
  double stop = 0.0;             // w_stop, >= 0
  // Terminal viability: |a_{H-1}| <= eps A and |v_{H-1}| <= V - dt eps A with
  // eps = 0.01 min(1, dt J / A), so that the last state can be continued within the limits (one
  // jerk step to a = 0, then constant velocity). Without it the MPC may end "about to violate"
  // (v = V, a > 0: there is no constraint past the horizon), and a later chunk stitched near the
  // end of this one would start from a state with no feasible continuation.
  bool viable_terminal_state = true;
};

struct InteriorPointSettings {
  int max_iterations = 50;
  double tolerance = 1e-9;      // on normalised box residuals, complementarity and stationarity
  double step_fraction = 0.99;  // fraction-to-the-boundary rule
  // When round-off stops the iteration (a Riccati pivot loses positivity near the optimum at very
  // tight tolerances), an iterate within this tolerance still counts as solved.
  double acceptable_tolerance = 1e-8;
};

enum class QpStatus {
  kSolved,
  kMaxIterations,     // tolerance not reached (the caller falls back)
  kPrimalInfeasible,  // the limits cannot hold from the initial state (box residual stuck)
  kNonFinite,         // NaN/inf in the reference or the initial state
  kNumericalFailure,  // a Riccati pivot was not positive or an iterate became non-finite
};

const char* to_string(QpStatus status);

struct QpInfo {
  QpStatus status = QpStatus::kSolved;
  int iterations = 0;
  double primal_residual = 0;               // max box residual, in units of the limit
  double stationarity = 0;                  // max reduced gradient
  double complementarity = 0;               // mean s * lambda
  bool terminal_viability_relaxed = false;  // the viability box was infeasible: solved without it
};

class JointQp {
 public:
  // horizon >= 2, dt > 0, weights and limits valid (checked by the caller's options).
  JointQp(int horizon, double dt, const MpcWeights& weights, const KinematicLimits& limits,
          const InteriorPointSettings& settings = {});

  int horizon() const { return horizon_; }
  double dt() const { return dt_; }

  // Solves for `reference` ([horizon] positions, rad) from `initial`. warm_shift >= 0 starts from
  // the previous solve's jerk sequence shifted by that many steps (0 = same timing); < 0 starts
  // cold. The solution (see q() ...) is replaced on every call, also when not solved (then it
  // is the last iterate, rolled out). Never throws, never allocates.
  QpInfo solve(const double* reference, const JointState& initial, int warm_shift);

  // The last solution, rolled out from the initial state: q, v, a of length horizon (index 0 is
  // the initial state), j of length horizon - 1. Units rad, rad/s, rad/s^2, rad/s^3.
  const std::vector<double>& q() const { return q_; }
  const std::vector<double>& v() const { return v_; }
  const std::vector<double>& a() const { return a_; }
  const std::vector<double>& j() const { return j_; }

 private:
  QpInfo solve_once(const double* reference, const JointState& initial, int warm_shift);
  // Riccati factorization of the Newton system (when `factor`) and solve for the linear term
  // grad + rho; writes dx_, du_. Returns false on a non-positive pivot.
  bool newton_direction(bool factor);
  void export_solution();

  int horizon_;
  double dt_;
  MpcWeights weights_;
  KinematicLimits limits_;
  InteriorPointSettings settings_;
  // Normalised dynamics x_{t+1} = A x_t + B u_t with A = [[1, a01, 0], [0, 1, a12], [0, 0, 1]],
  // B = [0, 0, b2]; state cost diagonal (qq_t, qv_t, qa) and input cost ru.
  double a01_ = 0, a12_ = 0, b2_ = 0;
  std::vector<double> cost_q_, cost_v_;  // [H]
  double cost_a_ = 0, cost_u_ = 0;
  double x0_[3] = {0, 0, 0};

  // Primal iterate: states [H][3], inputs [H-1]; linear cost on q [H].
  std::vector<double> x_, u_, lin_q_;
  bool has_solution_ = false;
  // Box constraints, index b = 3 (t - 1) + k for t = 1..H-1: k = 0 v'_t, 1 a'_t, 2 u_{t-1}.
  std::vector<double> s_up_, s_lo_, l_up_, l_lo_, sigma_, rho_, r_up_, r_lo_;
  std::vector<double> ds_up_, ds_lo_, dl_up_, dl_lo_, inv_up_, inv_lo_, box_hi_;
  // Riccati storage per stage t = 0..H-2: gains and the pieces the corrector pass reuses.
  std::vector<double> quu_, qux_, gain_k_, gain_ff_, p_lin_;
  std::vector<double> dx_, du_, grad_x_, grad_u_;
  std::vector<double> q_, v_, a_, j_;
};

}  // namespace fluxvla::postprocess
