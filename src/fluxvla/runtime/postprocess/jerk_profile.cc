#include "fluxvla/runtime/postprocess/jerk_profile.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace fluxvla::postprocess {
namespace {

// Up to 3 phases taking (v, a) to (v_target, 0) in minimum time under |a| <= A, |j| <= J.
// Returns the number of phases written (zero-length phases are skipped).
int velocity_change(double v, double a, double v_target, double A, double J, JerkPhase* phases) {
  const double v_natural = v + a * std::fabs(a) / (2.0 * J);
  const double s = v_target >= v_natural ? 1.0 : -1.0;
  // Mirror so that the change is "upwards": acceleration rises to `peak`, then returns to 0.
  const double vm = s * v, am = s * a, vtm = s * v_target;
  double peak = std::sqrt(std::max(0.0, (2.0 * J * (vtm - vm) + am * am) / 2.0));
  double hold = 0.0;
  if (peak > A) {
    peak = A;
    const double t_ramp = std::fabs(peak - am) / J;
    const double dv_ramp = 0.5 * (am + peak) * t_ramp;
    hold = std::max(0.0, (vtm - vm - dv_ramp - A * A / (2.0 * J)) / A);
  }
  int n = 0;
  const double t1 = std::fabs(peak - am) / J;
  if (t1 > 0) phases[n++] = {t1, s * (peak >= am ? J : -J)};
  if (hold > 0) phases[n++] = {hold, 0.0};
  const double t3 = peak / J;
  if (t3 > 0) phases[n++] = {t3, -s * J};
  return n;
}

struct Plan {
  JerkPhase phases[7];
  int n = 0;
};

// Position reached by (start) -> (v_peak, 0) -> (0, 0) without cruise; fills `plan`.
double rest_position(const JointState& start, double v_peak, const KinematicLimits& l, Plan* plan) {
  const double A = l.max_acceleration, J = l.max_jerk;
  plan->n = velocity_change(start.velocity, start.acceleration, v_peak, A, J, plan->phases);
  // The second change starts exactly at (v_peak, 0).
  const int n1 = plan->n;
  plan->n += velocity_change(v_peak, 0.0, 0.0, A, J, plan->phases + n1);
  JointState s = start;
  for (int i = 0; i < n1; ++i) s = integrate(s, plan->phases[i].jerk, plan->phases[i].duration_s);
  s.velocity = v_peak;  // remove round-off before the second segment
  s.acceleration = 0.0;
  for (int i = n1; i < plan->n; ++i) s = integrate(s, plan->phases[i].jerk, plan->phases[i].duration_s);
  return s.position;
}

// Root of a monotone-or-not continuous f on [lo, hi] with f(lo), f(hi) of opposite signs:
// Illinois (modified regula falsi) with a bisection safeguard.
template <class F>
double find_root(double lo, double hi, double flo, double fhi, double scale, F&& f) {
  double x = lo;
  int side = 0;
  for (int iter = 0; iter < 200; ++iter) {
    x = (lo * fhi - hi * flo) / (fhi - flo);
    if (!(x > lo && x < hi)) x = 0.5 * (lo + hi);
    const double fx = f(x);
    if (std::fabs(fx) <= 1e-14 * scale || hi - lo <= 1e-15 * (std::fabs(lo) + std::fabs(hi))) break;
    if ((fx > 0) == (fhi > 0)) {
      hi = x;
      fhi = fx;
      if (side == 1) flo *= 0.5;
      side = 1;
    } else {
      lo = x;
      flo = fx;
      if (side == -1) fhi *= 0.5;
      side = -1;
    }
  }
  return x;
}

}  // namespace

const char* to_string(ProfileStatus status) {
  switch (status) {
    case ProfileStatus::kOk: return "ok";
    case ProfileStatus::kInadmissibleStart: return "inadmissible_start";
    case ProfileStatus::kNonFinite: return "non_finite";
  }
  return "unknown";
}

double JerkProfile::duration_s() const {
  double t = 0;
  for (int i = 0; i < num_phases; ++i) t += phases[i].duration_s;
  return t;
}

JointState JerkProfile::at(double t) const {
  JointState s = start;
  for (int i = 0; i < num_phases; ++i) {
    const JerkPhase& p = phases[i];
    if (t <= p.duration_s) return integrate(s, p.jerk, std::max(0.0, t));
    s = integrate(s, p.jerk, p.duration_s);
    t -= p.duration_s;
  }
  return s;
}

JointState JerkProfile::end() const { return at(duration_s()); }

bool is_admissible_start(const JointState& s, const KinematicLimits& l, double tolerance) {
  const double v_natural = s.velocity + s.acceleration * std::fabs(s.acceleration) / (2.0 * l.max_jerk);
  return std::fabs(s.acceleration) <= l.max_acceleration * (1 + tolerance) &&
         std::fabs(s.velocity) <= l.max_velocity * (1 + tolerance) &&
         std::fabs(v_natural) <= l.max_velocity * (1 + tolerance);
}

ProfileStatus plan_to_rest(const JointState& start, double target, const KinematicLimits& l,
                           JerkProfile* out) {
  out->start = start;
  out->num_phases = 0;
  if (!std::isfinite(start.position) || !std::isfinite(start.velocity) ||
      !std::isfinite(start.acceleration) || !std::isfinite(target)) {
    out->start = {std::isfinite(start.position) ? start.position : 0.0, 0.0, 0.0};
    return ProfileStatus::kNonFinite;
  }
  const ProfileStatus status =
      is_admissible_start(start, l) ? ProfileStatus::kOk : ProfileStatus::kInadmissibleStart;
  const double V = l.max_velocity;
  const double scale = 1.0 + std::fabs(target) + std::fabs(start.position);
  // Candidates from every family; the fastest one that ends at the target wins. The distance
  // functions are continuous but not monotone (kinks where a phase direction flips), so each is
  // sampled between its breakpoints and every sign change is refined.
  double best_t = std::numeric_limits<double>::infinity();
  Plan plan;
  auto consider = [&](const Plan& p, double cruise_s, int cruise_at) {
    double t = cruise_s;
    for (int i = 0; i < p.n; ++i) t += p.phases[i].duration_s;
    if (!(t < best_t)) return;
    best_t = t;
    out->num_phases = 0;
    for (int i = 0; i < p.n; ++i) {
      if (i == cruise_at && cruise_s > 0) out->phases[out->num_phases++] = {cruise_s, 0.0};
      if (p.phases[i].duration_s > 0) out->phases[out->num_phases++] = p.phases[i];
    }
    if (cruise_at >= p.n && cruise_s > 0) out->phases[out->num_phases++] = {cruise_s, 0.0};
  };
  auto search = [&](auto&& f, const double* breaks, int num_breaks) {
    constexpr int kSamples = 3;  // per breakpoint interval; validated against Ruckig (tests/interop)
    double x_prev = breaks[0], f_prev = f(x_prev);
    if (f_prev == 0) consider(plan, 0, 99);
    for (int b = 0; b + 1 < num_breaks; ++b) {
      for (int k = 1; k <= kSamples; ++k) {
        const double x = breaks[b] + (breaks[b + 1] - breaks[b]) * k / kSamples;
        const double fx = f(x);
        if (fx == 0) {
          consider(plan, 0, 99);
        } else if ((fx > 0) != (f_prev > 0) && f_prev != 0) {
          const double lo = std::min(x_prev, x), hi = std::max(x_prev, x);
          const double root = find_root(lo, hi, x_prev < x ? f_prev : fx, x_prev < x ? fx : f_prev, scale, f);
          f(root);
          consider(plan, 0, 99);
        }
        x_prev = x;
        f_prev = fx;
      }
    }
  };
  // Family 1: (v0, a0) -> (v_peak, 0) [-> cruise] -> (0, 0).
  auto f1 = [&](double v_peak) { return rest_position(start, v_peak, l, &plan) - target; };
  auto tail_length = [&](double v_peak) {
    JerkPhase tail[3];
    return velocity_change(v_peak, 0.0, 0.0, l.max_acceleration, l.max_jerk, tail);
  };
  const double f_hi = f1(V);
  if (f_hi <= 0) consider(plan, -f_hi / V, plan.n - tail_length(V));
  const double f_lo = f1(-V);
  if (f_lo >= 0) consider(plan, f_lo / V, plan.n - tail_length(-V));
  {
    double breaks[4];
    int nb = 0;
    const double v_nat = std::clamp(
        start.velocity + start.acceleration * std::fabs(start.acceleration) / (2.0 * l.max_jerk), -V, V);
    breaks[nb++] = -V;
    for (double b : {std::min(v_nat, 0.0), std::max(v_nat, 0.0)}) {
      if (b > breaks[nb - 1] && b < V) breaks[nb++] = b;
    }
    breaks[nb++] = V;
    search(f1, breaks, nb);
  }
  // Family 2: relax the acceleration part-way towards zero first, then change velocity to rest
  // (UDUD with the first hump cut off); fastest when a0 already brakes and there is room to spare.
  const double a0 = start.acceleration;
  if (a0 != 0.0) {
    auto f2 = [&](double a_mid) {
      const double t1 = std::fabs(a0 - a_mid) / l.max_jerk;
      const double j1 = a_mid > a0 ? l.max_jerk : -l.max_jerk;
      plan.phases[0] = {t1, j1};
      JointState s = integrate(start, j1, t1);
      s.acceleration = a_mid;
      plan.n = 1 + velocity_change(s.velocity, a_mid, 0.0, l.max_acceleration, l.max_jerk, plan.phases + 1);
      for (int i = 1; i < plan.n; ++i) s = integrate(s, plan.phases[i].jerk, plan.phases[i].duration_s);
      return s.position - target;
    };
    const double breaks[2] = {std::min(0.0, a0), std::max(0.0, a0)};
    search(f2, breaks, 2);
  }
  if (!std::isfinite(best_t)) {
    // Unreachable for admissible inputs (family 1 always brackets the target); hold position.
    out->num_phases = 0;
    return ProfileStatus::kNonFinite;
  }
  return status;
}

}  // namespace fluxvla::postprocess

namespace fluxvla::postprocess {

void plan_stop(const JointState& start, const KinematicLimits& l, JerkProfile* out) {
  out->start = start;
  JerkPhase phases[3];
  const int n =
      velocity_change(start.velocity, start.acceleration, 0.0, l.max_acceleration, l.max_jerk, phases);
  out->num_phases = 0;
  for (int i = 0; i < n; ++i) out->phases[out->num_phases++] = phases[i];
}

ProfileStatus step_towards(JointState* state, double target, double dt, const KinematicLimits& limits) {
  JerkProfile profile;
  const ProfileStatus status = plan_to_rest(*state, target, limits, &profile);
  if (status == ProfileStatus::kNonFinite) return status;
  if (profile.duration_s() <= dt) {
    *state = {target, 0.0, 0.0};
  } else {
    *state = profile.at(dt);
  }
  return status;
}

}  // namespace fluxvla::postprocess
