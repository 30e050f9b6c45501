#include "fluxvla/runtime/postprocess/jerk_profile.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <cstdio>
#include <cstdlib>
struct Ctr{long plans=0,search=0,iters=0,f2=0,cruise=0,stop=0,evals=0; ~Ctr(){std::fprintf(stderr,"plans %ld search %ld f2 %ld cruise %ld stop %ld iters/solve %.2f\n",plans,search,f2,cruise,stop,double(iters)/(plans-search-cruise-stop));}} g_ctr;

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


// ---- Closed-form profile selection (plan_to_rest; the derivation is in the header) ----

// A start state seen in a frame mirrored by the sign `d` (d = +1 or -1), with the two
// constants of the distance formulas: c = a^2/2 - J v and k = a^3/3 - J v a.
struct MirroredStart {
  double v = 0, a = 0, c = 0, k = 0;
};

MirroredStart mirrored(const JointState& start, double d, double J) {
  MirroredStart m;
  m.v = d * start.velocity;
  m.a = d * start.acceleration;
  m.c = 0.5 * m.a * m.a - J * m.v;
  m.k = m.a * (m.a * m.a / 3.0 - J * m.v);
  return m;
}

// A distance and its derivative with respect to the chain parameter.
struct Distance {
  double x = 0, dx = 0;
};

// (v, a) -> (w, 0) upwards, parametrised by the unconstrained acceleration peak u = sqrt(J w + c)
// (u >= max(a, 0)); the peak is cut at A (a hold phase) when u > A. dx is d/du.
inline Distance first_change(const MirroredStart& m, double u, double A, double J) {
  const double u2 = u * u, J2 = J * J;
  if (u <= A) return {(u * (u2 - 2.0 * m.c) + m.k) / J2, u2 / J2 + 2.0 * (u2 - m.c) / J2};
  const double w = (u2 - m.c) / J;
  return {((u2 + A * A) * (0.5 * u2 - m.c) / A + m.k) / J2, (w / A + 0.5 * A / J) * 2.0 * u / J};
}

// (w, 0) -> (0, 0) for w >= 0; dx is d/dw.
inline Distance second_change(double w, double A, double J) {
  if (J * w <= A * A) {
    const double r = std::sqrt(w / J);
    return {w * r, 1.5 * r};
  }
  return {0.5 * w * (w / A + A / J), w / A + 0.5 * A / J};
}

// Chain segment 1: (v, a) -> (w, 0) -> (0, 0), w = (u^2 - c) / J >= 0; dx is d/du.
inline Distance peak_then_stop(const MirroredStart& m, double u, double A, double J) {
  const double w = std::max(0.0, (u * u - m.c) / J);
  const Distance first = first_change(m, u, A, J);
  const Distance second = second_change(w, A, J);
  return {first.x + second.x, first.dx + second.dx * 2.0 * u / J};
}

// Chain segment 2 (a < 0 < v + a|a|/2J): ramp a up to r in [a, 0], then stop (acceleration down
// to -q, q = sqrt(r^2 + g), g = J v - a^2/2 = -c, held at -A when q > A, back to 0); dx is d/dr.
inline Distance relax_then_stop(const MirroredStart& m, double r, double A, double J) {
  const double g = -m.c, J2 = J * J, r2 = r * r;
  const double q2 = r2 + g, q = std::sqrt(q2);
  if (q <= A) return {(m.k + r * (r2 + 2.0 * g) + q2 * q) / J2, (2.0 * g + 3.0 * r * (r + q)) / J2};
  const double x = A * m.k + r2 * (0.5 * r2 + A * r + 0.5 * A * A + g) + 2.0 * A * g * r + 0.5 * g * (A * A + g);
  return {x / (J2 * A), (A + r) * (r * (A + 2.0 * r) + 2.0 * g) / (A * J2)};
}

// Root of f(x) = y on [lo, hi] for f increasing and convex, f(lo) <= y <= f(hi): Newton from the
// secant point, bracketed (a step leaving the bracket bisects). Returns false without convergence.
template <class F>
bool solve_increasing(F&& f, double y, double lo, double hi, double f_lo, double f_hi, double tolerance,
                      double* root) {
  double x = f_hi > f_lo ? lo + (hi - lo) * ((y - f_lo) / (f_hi - f_lo)) : 0.5 * (lo + hi);
  for (int iter = 0; iter < 64; ++iter) {
    ++g_ctr.iters;
    const Distance d = f(x);
    const double residual = d.x - y;
    if (std::fabs(residual) <= tolerance) {
      *root = x;
      return true;
    }
    if (residual < 0) {
      lo = x;
    } else {
      hi = x;
    }
    double next = x - residual / d.dx;
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (next == x || hi - lo <= 4e-16 * std::fabs(hi)) {
      *root = next;
      return std::fabs(f(next).x - y) <= 1e6 * tolerance;
    }
    x = next;
  }
  return false;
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

ProfileStatus plan_to_rest_by_search(const JointState& start, double target, const KinematicLimits& l,
                                     JerkProfile* out) {
  ++g_ctr.search;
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


ProfileStatus plan_to_rest(const JointState& start, double target, const KinematicLimits& l, JerkProfile* out) {
  const double V = l.max_velocity, A = l.max_acceleration, J = l.max_jerk;
  const double v0 = start.velocity, a0 = start.acceleration;
  const double v_natural = v0 + a0 * std::fabs(a0) / (2.0 * J);
  ++g_ctr.plans;
  // Closed-form selection needs a strictly admissible, finite start; the rest (non-finite input,
  // starts forcing a violation, or the round-off of a start on a limit) takes the search.
  if (!(std::fabs(a0) <= A && std::fabs(v0) <= V && std::fabs(v_natural) <= V && std::isfinite(start.position) &&
        std::isfinite(target))) {
    return plan_to_rest_by_search(start, target, l, out);
  }
  out->start = start;
  out->num_phases = 0;
  auto emit = [out](const JerkPhase* phases, int n) {
    for (int i = 0; i < n; ++i) {
      if (phases[i].duration_s > 0) out->phases[out->num_phases++] = phases[i];
    }
  };
  JerkPhase phases[4];
  // The stop: the fastest way to v = a = 0, upwards (in the frame mirrored by s) when v_natural <= 0.
  const double s = v_natural <= 0 ? 1.0 : -1.0;
  const MirroredStart stop_frame = mirrored(start, s, J);
  const double u_stop = std::sqrt(std::max(0.0, stop_frame.c));
  const double stop_x = first_change(stop_frame, u_stop, A, J).x;  // in the s frame
  const double delta = (target - start.position) - s * stop_x;
  if (delta == 0) {++g_ctr.stop;
    emit(phases, velocity_change(v0, a0, 0.0, A, J, phases));
    return ProfileStatus::kOk;
  }
  // Mirror so that the target lies beyond the stop (D > the stop's distance).
  const double d = delta > 0 ? 1.0 : -1.0;
  const double D = d * (target - start.position);
  const MirroredStart m = d == s ? stop_frame : mirrored(start, d, J);
  const double D_stop = d * s * stop_x;
  const double scale = 1.0 + std::fabs(target) + std::fabs(start.position);
  const double tolerance = 2e-15 * scale;
  double u_lo = 0, D_lo = D_stop;
  if (d == s) {
    u_lo = u_stop;  // segment 1 starts at the stop itself (w = 0)
  } else if (m.a < 0) {
    // Segment 2 first: relax the braking acceleration, up to r = 0 where segment 1 starts (w = v_natural).
    u_lo = 0;
    D_lo = peak_then_stop(m, 0.0, A, J).x;
    if (D < D_lo) {
      ++g_ctr.f2;
      double r = 0;
      const auto f = [&](double x) { return relax_then_stop(m, x, A, J); };
      if (!solve_increasing(f, D, m.a, 0.0, D_stop, D_lo, tolerance, &r)) {
        return plan_to_rest_by_search(start, target, l, out);
      }
      const double r_orig = d * r;
      phases[0] = {std::fabs(a0 - r_orig) / J, r_orig > a0 ? J : -J};
      JointState x = integrate(start, phases[0].jerk, phases[0].duration_s);
      emit(phases, 1);
      emit(phases, velocity_change(x.velocity, r_orig, 0.0, A, J, phases));
      return ProfileStatus::kOk;
    }
  } else {
    u_lo = m.a;  // segment 1 starts at the stop (the acceleration ramps to 0 at w = v_natural)
  }
  const double u_hi = std::sqrt(J * V + m.c);  // w = V
  if (!(u_hi >= u_lo)) return plan_to_rest_by_search(start, target, l, out);
  const double D_hi = peak_then_stop(m, u_hi, A, J).x;
  double w = V, cruise_s = 0;
  if (D >= D_hi) {
    cruise_s = (D - D_hi) / V; ++g_ctr.cruise;
  } else {
    double u = 0;
    const auto f = [&](double x) { return peak_then_stop(m, x, A, J); };
    if (!solve_increasing(f, D, u_lo, u_hi, D_lo, D_hi, tolerance, &u)) {
      return plan_to_rest_by_search(start, target, l, out);
    }
    w = std::clamp((u * u - m.c) / J, 0.0, V);
  }
  emit(phases, velocity_change(v0, a0, d * w, A, J, phases));
  if (cruise_s > 0) out->phases[out->num_phases++] = {cruise_s, 0.0};
  emit(phases, velocity_change(d * w, 0.0, 0.0, A, J, phases));
  return ProfileStatus::kOk;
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
