#include "fluxvla/runtime/postprocess/joint_qp.h"

#include <algorithm>
#include <cmath>

#include "fluxvla/core/check.h"

namespace fluxvla::postprocess {

const char* to_string(QpStatus status) {
  switch (status) {
    case QpStatus::kSolved: return "solved";
    case QpStatus::kMaxIterations: return "max_iterations";
    case QpStatus::kPrimalInfeasible: return "primal_infeasible";
    case QpStatus::kNonFinite: return "non_finite";
    case QpStatus::kNumericalFailure: return "numerical_failure";
  }
  return "unknown";
}

JointQp::JointQp(int horizon, double dt, const MpcWeights& weights, const KinematicLimits& limits,
                 const InteriorPointSettings& settings)
    : horizon_(horizon), dt_(dt), weights_(weights), limits_(limits), settings_(settings) {
  FLUXVLA_DEMAND(horizon >= 2 && dt > 0);
  const int H = horizon;
  const double V = limits.max_velocity, A = limits.max_acceleration, J = limits.max_jerk;
  // Normalised variables v' = v / V, a' = a / A, u = j / J (boxes become [-1, 1]).
  a01_ = dt * V;
  a12_ = dt * A / V;
  b2_ = dt * J / A;
  const double lam = weights.regularization;
  cost_q_.assign(H, 2 * weights.tracking);
  cost_q_[H - 1] += 2 * weights.terminal;
  cost_v_.assign(H, 2 * lam * V * V);
  cost_v_[H - 1] += 2 * weights.stop * V * V;
  cost_a_ = 2 * lam * dt * dt * A * A;
  cost_u_ = 2 * lam * dt * dt * J * J;
  x_.assign(3 * H, 0.0);
  dx_.assign(3 * H, 0.0);
  grad_x_.assign(3 * H, 0.0);
  u_.assign(H - 1, 0.0);
  du_.assign(H - 1, 0.0);
  grad_u_.assign(H - 1, 0.0);
  lin_q_.assign(H, 0.0);
  const size_t nb = 3 * static_cast<size_t>(H - 1);
  for (auto* v : {&s_up_, &s_lo_, &l_up_, &l_lo_, &sigma_, &rho_, &r_up_, &r_lo_, &ds_up_, &ds_lo_, &dl_up_,
                  &dl_lo_, &inv_up_, &inv_lo_}) {
    v->assign(nb, 0.0);
  }
  // Box half-widths (normalised): 1, except the terminal viability boxes (see the header).
  box_hi_.assign(nb, 1.0);
  if (weights.viable_terminal_state) {
    const double eps = 0.01 * std::min(1.0, b2_);
    box_hi_[3 * (H - 2) + 1] = eps;                               // |a_{H-1}| <= eps A
    box_hi_[3 * (H - 2) + 0] = std::max(1e-3, 1.0 - a12_ * eps);  // |v_{H-1}| <= V - dt eps A
  }
  quu_.assign(H - 1, 0.0);
  qux_.assign(3 * static_cast<size_t>(H - 1), 0.0);
  gain_k_.assign(3 * static_cast<size_t>(H - 1), 0.0);
  gain_ff_.assign(H - 1, 0.0);
  p_lin_.assign(3, 0.0);
  q_.assign(H, 0.0);
  v_.assign(H, 0.0);
  a_.assign(H, 0.0);
  j_.assign(H - 1, 0.0);
}

namespace {
// Box b = 3 (t - 1) + k: the variable it bounds.
}  // namespace

bool JointQp::newton_direction(bool factor) {
  const int H = horizon_;
  // Linear term of the Newton LQR: grad(f) + (l_up - l_lo) + rho on the boxes.
  auto lin_x = [&](int t, int k) {
    double g = grad_x_[3 * t + k];
    if (t >= 1 && k >= 1) g += rho_[3 * (t - 1) + k - 1];
    return g;
  };
  auto lin_u = [&](int t) { return grad_u_[t] + rho_[3 * t + 2]; };
  auto sig_x = [&](int t, int k) { return t >= 1 && k >= 1 ? sigma_[3 * (t - 1) + k - 1] : 0.0; };
  const double a01 = a01_, a12 = a12_, b2 = b2_;
  // Value function Hessian P (symmetric: p00 p01 p02 p11 p12 p22) and gradient p.
  double p00 = 0, p01 = 0, p02 = 0, p11 = 0, p12 = 0, p22 = 0;
  double p[3];
  if (factor) {
    p00 = cost_q_[H - 1];
    p11 = cost_v_[H - 1] + sig_x(H - 1, 1);
    p22 = cost_a_ + sig_x(H - 1, 2);
  }
  for (int k = 0; k < 3; ++k) p[k] = lin_x(H - 1, k);
  for (int t = H - 2; t >= 0; --t) {
    double* qux = &qux_[3 * t];
    if (factor) {
      // With A = [[1, a01, 0], [0, 1, a12], [0, 0, 1]] and B = b2 e3:
      // B'PA = b2 * row 2 of PA; A'PA written out; P <- Q - qux qux' / quu.
      const double quu = cost_u_ + sigma_[3 * t + 2] + b2 * b2 * p22;
      if (!(quu > 0) || !std::isfinite(quu)) return false;
      quu_[t] = quu;
      qux[0] = b2 * p02;
      qux[1] = b2 * (a01 * p02 + p12);
      qux[2] = b2 * (a12 * p12 + p22);
      const double inv = 1.0 / quu;
      for (int j = 0; j < 3; ++j) gain_k_[3 * t + j] = -qux[j] * inv;
      if (t > 0) {
        const double q00 = p00 + cost_q_[t];
        const double q01 = a01 * p00 + p01;
        const double q02 = a12 * p01 + p02;
        const double q11 = a01 * (a01 * p00 + 2 * p01) + p11 + cost_v_[t] + sig_x(t, 1);
        const double q12 = a01 * (a12 * p01 + p02) + a12 * p11 + p12;
        const double q22 = a12 * (a12 * p11 + 2 * p12) + p22 + cost_a_ + sig_x(t, 2);
        p00 = q00 - qux[0] * qux[0] * inv;
        p01 = q01 - qux[0] * qux[1] * inv;
        p02 = q02 - qux[0] * qux[2] * inv;
        p11 = q11 - qux[1] * qux[1] * inv;
        p12 = q12 - qux[1] * qux[2] * inv;
        p22 = q22 - qux[2] * qux[2] * inv;
      }
    }
    const double qu = lin_u(t) + b2 * p[2];
    const double ff = -qu / quu_[t];
    gain_ff_[t] = ff;
    if (t > 0) {
      const double p0 = p[0], p1 = p[1], p2 = p[2];
      p[0] = lin_x(t, 0) + p0 + qux[0] * ff;
      p[1] = lin_x(t, 1) + a01 * p0 + p1 + qux[1] * ff;
      p[2] = lin_x(t, 2) + a12 * p1 + p2 + qux[2] * ff;
    }
  }
  dx_[0] = dx_[1] = dx_[2] = 0.0;
  for (int t = 0; t + 1 < H; ++t) {
    const double* x = &dx_[3 * t];
    const double du =
        gain_k_[3 * t] * x[0] + gain_k_[3 * t + 1] * x[1] + gain_k_[3 * t + 2] * x[2] + gain_ff_[t];
    du_[t] = du;
    double* xn = &dx_[3 * t + 3];
    xn[0] = x[0] + a01 * x[1];
    xn[1] = x[1] + a12 * x[2];
    xn[2] = x[2] + b2 * du;
  }
  return true;
}

void JointQp::export_solution() {
  const int H = horizon_;
  double q = x0_[0], v = x0_[1], a = x0_[2];
  for (int t = 0; t < H; ++t) {
    q_[t] = q;
    v_[t] = v * limits_.max_velocity;
    a_[t] = a * limits_.max_acceleration;
    if (t + 1 == H) break;
    const double u = std::clamp(u_[t], -1.0, 1.0);
    j_[t] = u * limits_.max_jerk;
    q += a01_ * v;
    v += a12_ * a;
    a += b2_ * u;
  }
}

QpInfo JointQp::solve(const double* reference, const JointState& initial, int warm_shift) {
  QpInfo info = solve_once(reference, initial, warm_shift);
  if (info.status == QpStatus::kPrimalInfeasible && weights_.viable_terminal_state) {
    // The terminal viability box can be out of reach (e.g. a horizon too short to brake a large
    // initial acceleration): solve the plain problem instead and say so.
    const int b = 3 * (horizon_ - 2);
    const double v_hi = box_hi_[b], a_hi = box_hi_[b + 1];
    box_hi_[b] = box_hi_[b + 1] = 1.0;
    const int first_iterations = info.iterations;
    info = solve_once(reference, initial, -1);
    info.iterations += first_iterations;
    info.terminal_viability_relaxed = true;
    box_hi_[b] = v_hi;
    box_hi_[b + 1] = a_hi;
  }
  return info;
}

QpInfo JointQp::solve_once(const double* reference, const JointState& initial, int warm_shift) {
  QpInfo info;
  const int H = horizon_;
  const int nb = 3 * (H - 1);
  bool finite = std::isfinite(initial.position) && std::isfinite(initial.velocity) &&
                std::isfinite(initial.acceleration);
  for (int t = 0; t < H && finite; ++t) finite = std::isfinite(reference[t]);
  if (!finite) {
    info.status = QpStatus::kNonFinite;
    return info;
  }
  double lin_scale = 1.0;
  for (int t = 0; t < H; ++t) {
    lin_q_[t] = -2 * weights_.tracking * reference[t];
    lin_scale = std::max(lin_scale, std::fabs(lin_q_[t]));
  }
  lin_q_[H - 1] -= 2 * weights_.terminal * reference[H - 1];
  x0_[0] = initial.position;
  x0_[1] = initial.velocity / limits_.max_velocity;
  x0_[2] = initial.acceleration / limits_.max_acceleration;
  // Primal start: the previous jerk sequence shifted (warm) or zero jerk (cold).
  if (warm_shift >= 0 && has_solution_) {
    if (warm_shift > 0) {
      for (int t = 0; t + 1 < H; ++t) u_[t] = u_[std::min(t + warm_shift, H - 2)];
    }
  } else {
    std::fill(u_.begin(), u_.end(), 0.0);
  }
  has_solution_ = true;
  auto rollout = [&] {
    x_[0] = x0_[0];
    x_[1] = x0_[1];
    x_[2] = x0_[2];
    for (int t = 0; t + 1 < H; ++t) {
      const double* x = &x_[3 * t];
      double* xn = &x_[3 * t + 3];
      xn[0] = x[0] + a01_ * x[1];
      xn[1] = x[1] + a12_ * x[2];
      xn[2] = x[2] + b2_ * u_[t];
    }
  };
  rollout();
  for (int t = 1, b = 0; t < H; ++t) {
    const double zs[3] = {x_[3 * t + 1], x_[3 * t + 2], u_[t - 1]};
    for (int k = 0; k < 3; ++k, ++b) {
      s_up_[b] = std::max(box_hi_[b] - zs[k], 0.1 * box_hi_[b]);
      s_lo_[b] = std::max(box_hi_[b] + zs[k], 0.1 * box_hi_[b]);
      l_up_[b] = 1.0 / s_up_[b];
      l_lo_[b] = 1.0 / s_lo_[b];
    }
  }
  const double tol = settings_.tolerance;
  info.status = QpStatus::kMaxIterations;
  int it = 0;
  for (it = 0; it < settings_.max_iterations; ++it) {
    // Residuals and gradient.
    for (int t = 0; t < H; ++t) {
      grad_x_[3 * t] = cost_q_[t] * x_[3 * t] + lin_q_[t];
      grad_x_[3 * t + 1] = cost_v_[t] * x_[3 * t + 1];
      grad_x_[3 * t + 2] = cost_a_ * x_[3 * t + 2];
    }
    for (int t = 0; t + 1 < H; ++t) grad_u_[t] = cost_u_ * u_[t];
    // One pass over the boxes: residuals, complementarity, multiplier gradient, and the
    // predictor's barrier terms (divisions dominate the cost per box: 1/s once per iteration).
    double r_max = 0, mu = 0;
    for (int t = 1, b = 0; t < H; ++t) {
      double* zs[3] = {&x_[3 * t + 1], &x_[3 * t + 2], &u_[t - 1]};
      double* gs[3] = {&grad_x_[3 * t + 1], &grad_x_[3 * t + 2], &grad_u_[t - 1]};
      for (int k = 0; k < 3; ++k, ++b) {
        const double z = *zs[k];
        const double su = s_up_[b], sl = s_lo_[b], lu = l_up_[b], ll = l_lo_[b];
        const double ru = z + su - box_hi_[b], rl = -z + sl - box_hi_[b];
        r_up_[b] = ru;
        r_lo_[b] = rl;
        r_max = std::max(r_max, std::max(std::fabs(ru), std::fabs(rl)));
        mu += su * lu + sl * ll;
        *gs[k] += lu - ll;
        const double iu = 1.0 / su, il = 1.0 / sl;
        inv_up_[b] = iu;
        inv_lo_[b] = il;
        sigma_[b] = lu * iu + ll * il;
        rho_[b] = (-su * lu + lu * ru) * iu - (-sl * ll + ll * rl) * il;
      }
    }
    mu /= 2.0 * nb;
    // Stationarity: reduced gradient through the adjoint of the dynamics.
    double psi[3] = {grad_x_[3 * (H - 1)], grad_x_[3 * (H - 1) + 1], grad_x_[3 * (H - 1) + 2]};
    double stat = 0;
    for (int t = H - 2; t >= 0; --t) {
      stat = std::max(stat, std::fabs(grad_u_[t] + b2_ * psi[2]));
      const double p0 = psi[0], p1 = psi[1], p2 = psi[2];
      psi[0] = grad_x_[3 * t] + p0;
      psi[1] = grad_x_[3 * t + 1] + a01_ * p0 + p1;
      psi[2] = grad_x_[3 * t + 2] + a12_ * p1 + p2;
    }
    info.primal_residual = r_max;
    info.stationarity = stat;
    info.complementarity = mu;
    if (!std::isfinite(r_max + mu + stat)) {
      info.status = QpStatus::kNumericalFailure;
      break;
    }
    if (r_max <= tol && mu <= tol && stat <= tol * lin_scale) {
      info.status = QpStatus::kSolved;
      break;
    }
    // Diverging multipliers with a box residual that does not vanish: the boxes cannot hold.
    if (mu > 1e12 && r_max > 1e-6) {
      info.status = QpStatus::kPrimalInfeasible;
      break;
    }
    // Predictor (affine scaling) direction; sigma_ and rho_ were set in the pass above.
    if (!newton_direction(true)) {
      // Round-off at very tight tolerances: keep the current iterate if it is acceptable.
      const double acc = settings_.acceptable_tolerance;
      info.status = r_max <= acc && mu <= acc && stat <= acc * lin_scale ? QpStatus::kSolved
                                                                         : QpStatus::kNumericalFailure;
      break;
    }
    // Slack / multiplier steps of every box from the Newton direction, fused with the
    // fraction-to-the-boundary step length (divides only where the step actually shrinks).
    auto box_steps = [&]<bool kCorrector>(double target_mu) {
      double alpha = 1.0;
      for (int t = 1, b = 0; t < H; ++t) {
        const double dzs[3] = {dx_[3 * t + 1], dx_[3 * t + 2], du_[t - 1]};
        for (int k = 0; k < 3; ++k, ++b) {
          const double dz = dzs[k];
          double rc_up = s_up_[b] * l_up_[b] - target_mu, rc_lo = s_lo_[b] * l_lo_[b] - target_mu;
          if constexpr (kCorrector) {
            rc_up += ds_up_[b] * dl_up_[b];
            rc_lo += ds_lo_[b] * dl_lo_[b];
          }
          const double dsu = -r_up_[b] - dz, dsl = -r_lo_[b] + dz;
          const double dlu = (-rc_up - l_up_[b] * dsu) * inv_up_[b];
          const double dll = (-rc_lo - l_lo_[b] * dsl) * inv_lo_[b];
          ds_up_[b] = dsu;
          ds_lo_[b] = dsl;
          dl_up_[b] = dlu;
          dl_lo_[b] = dll;
          if (s_up_[b] + alpha * dsu < 0) alpha = -s_up_[b] / dsu;
          if (s_lo_[b] + alpha * dsl < 0) alpha = -s_lo_[b] / dsl;
          if (l_up_[b] + alpha * dlu < 0) alpha = -l_up_[b] / dlu;
          if (l_lo_[b] + alpha * dll < 0) alpha = -l_lo_[b] / dll;
        }
      }
      return alpha;
    };
    const double alpha_aff = box_steps.template operator()<false>(0.0);
    double mu_aff = 0;
    for (int b = 0; b < nb; ++b) {
      mu_aff += (s_up_[b] + alpha_aff * ds_up_[b]) * (l_up_[b] + alpha_aff * dl_up_[b]) +
                (s_lo_[b] + alpha_aff * ds_lo_[b]) * (l_lo_[b] + alpha_aff * dl_lo_[b]);
    }
    mu_aff /= 2.0 * nb;
    const double ratio = std::clamp(mu_aff / mu, 0.0, 1.0);
    const double centering = ratio * ratio * ratio;
    // Corrector: same factorization, new right-hand side.
    for (int b = 0; b < nb; ++b) {
      const double rc_up = s_up_[b] * l_up_[b] + ds_up_[b] * dl_up_[b] - centering * mu;
      const double rc_lo = s_lo_[b] * l_lo_[b] + ds_lo_[b] * dl_lo_[b] - centering * mu;
      rho_[b] = (-rc_up + l_up_[b] * r_up_[b]) * inv_up_[b] - (-rc_lo + l_lo_[b] * r_lo_[b]) * inv_lo_[b];
    }
    newton_direction(false);
    const double alpha =
        std::min(1.0, settings_.step_fraction * box_steps.template operator()<true>(centering * mu));
    for (int i = 0; i < 3 * H; ++i) x_[i] += alpha * dx_[i];
    for (int t = 0; t + 1 < H; ++t) u_[t] += alpha * du_[t];
    for (int b = 0; b < nb; ++b) {
      s_up_[b] += alpha * ds_up_[b];
      s_lo_[b] += alpha * ds_lo_[b];
      l_up_[b] += alpha * dl_up_[b];
      l_lo_[b] += alpha * dl_lo_[b];
    }
  }
  info.iterations = it;
  if (info.status == QpStatus::kMaxIterations && info.primal_residual > 1e-6) {
    info.status = QpStatus::kPrimalInfeasible;
  }
  export_solution();
  return info;
}

}  // namespace fluxvla::postprocess
