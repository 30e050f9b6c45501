#include "fluxvla/runtime/postprocess/jerk_profile.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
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

// ---- Closed-form profile selection (plan_to_rest; the derivation is in the header) ----
// Distances are scaled by J^2 (X = J^2 x) so that the iterations need no division by J.

struct Limits {
  double A, J, inv_A, inv_J;
};

// The start state in a frame mirrored by d (+1 or -1), with the constants of the distance
// formulas: c = a^2/2 - J v and k = a^3/3 - J v a.
struct MirroredStart {
  double v = 0, a = 0, c = 0, k = 0;
};

MirroredStart mirrored(const JointState& start, double d, double J) {
  MirroredStart m;
  m.v = d * start.velocity;
  m.a = d * start.acceleration;
  m.c = 0.5 * m.a * m.a - J * m.v;
  m.k = m.a * (m.a * m.a * (1.0 / 3.0) - J * m.v);
  return m;
}

// A scaled distance and its first two derivatives with respect to a segment's parameter.
struct Distance {
  double x = 0, dx = 0, ddx = 0;
};

// (v, a) -> (w, 0) upwards, as a function of the unconstrained acceleration peak u = sqrt(J w + c)
// (u >= max(a, 0)); the peak is cut at A (a hold phase) when u > A. Derivatives in u.
inline Distance first_change(const MirroredStart& m, double u, const Limits& l) {
  const double u2 = u * u, A2 = l.A * l.A;
  if (u <= l.A) return {u * (u2 - 2.0 * m.c) + m.k, 3.0 * u2 - 2.0 * m.c, 6.0 * u};
  return {(u2 + A2) * (0.5 * u2 - m.c) * l.inv_A + m.k, u * (A2 - 2.0 * m.c + 2.0 * u2) * l.inv_A,
          (A2 - 2.0 * m.c + 6.0 * u2) * l.inv_A};
}

// (w, 0) -> (0, 0) as a function of the unconstrained acceleration peak p = sqrt(J w) >= 0.
// Derivatives in p.
inline Distance second_change(double p, const Limits& l) {
  const double p2 = p * p;
  if (p <= l.A) return {p2 * p, 3.0 * p2, 6.0 * p};
  return {0.5 * p2 * (p2 * l.inv_A + l.A), p * (2.0 * p2 * l.inv_A + l.A), 6.0 * p2 * l.inv_A + l.A};
}

// Segment 1: (v, a) -> (w, 0) -> (0, 0), w >= 0, parametrised by sigma = u + p. As
// u^2 - p^2 = c: u = (sigma + c/sigma)/2, p = (sigma - c/sigma)/2, with no square root and smooth
// at both ends of the segment. Derivatives in sigma.
inline Distance peak_then_stop(const MirroredStart& m, double sigma, const Limits& l) {
  const double inv = 1.0 / sigma, cs = m.c * inv, cs2 = cs * inv;
  const double u = 0.5 * (sigma + cs), p = std::max(0.0, 0.5 * (sigma - cs));
  const Distance first = first_change(m, u, l);
  const Distance second = second_change(p, l);
  const double du = 0.5 * (1.0 - cs2), dp = 0.5 * (1.0 + cs2), d2 = cs2 * inv;  // u'' = -p'' = c/sigma^3
  return {first.x + second.x, first.dx * du + second.dx * dp,
          first.ddx * du * du + second.ddx * dp * dp + (first.dx - second.dx) * d2};
}

// Segment 2 (a < 0 < v + a|a|/2J): ramp a up to r in [a, 0], then stop: the acceleration goes
// down to -q, q = sqrt(r^2 + g) with g = J v - a^2/2 = -c (held at -A when q > A), back to 0.
// Derivatives in r.
inline Distance relax_then_stop(const MirroredStart& m, double r, const Limits& l) {
  const double A = l.A, g = -m.c, r2 = r * r;
  const double q2 = r2 + g, q = std::sqrt(q2);
  if (q <= A)
    return {m.k + r * (r2 + 2.0 * g) + q2 * q, 2.0 * g + 3.0 * r * (r + q), 3.0 * (r + q) * (r + q) / q};
  const double x =
      A * m.k + r2 * (0.5 * r2 + A * r + 0.5 * A * A + g) + 2.0 * A * g * r + 0.5 * g * (A * A + g);
  return {x * l.inv_A, (A + r) * (r * (A + 2.0 * r) + 2.0 * g) * l.inv_A,
          (2.0 * g + 6.0 * r * (r + A) + A * A) * l.inv_A};
}

enum class Solve { kRoot, kBeyondHi, kFailed };

// Root of f(x) = y for f increasing on [lo, hi] with f(lo) <= y, starting from `x`: Halley's
// iteration (cubic convergence) kept inside the shrinking bracket (a step leaving it bisects).
// When f(hi) is not known to be >= y (`hi_known` false) it is evaluated the first time a step
// leaves the bracket upwards, and kBeyondHi returned when f(hi) < y. Converged when the residual
// is within `tolerance` or a step is below `x_tolerance` (the next error being ~ step^3).
template <class F>
Solve solve_increasing(F&& f, double y, double lo, double hi, bool hi_known, double x, double x_tolerance,
                       double tolerance, double* root) {
  if (!(x > lo && x < hi)) x = 0.5 * (lo + hi);
  for (int iter = 0; iter < 100; ++iter) {
    const Distance d = f(x);
    const double residual = d.x - y;
    if (std::fabs(residual) <= tolerance) {
      *root = x;
      return Solve::kRoot;
    }
    if (residual < 0) {
      lo = x;
    } else {
      hi = x;
      hi_known = true;
    }
    const double denominator = 2.0 * d.dx * d.dx - residual * d.ddx;
    const double step = denominator > 0 ? 2.0 * residual * d.dx / denominator : residual / d.dx;
    double next = x - step;
    if (!(next > lo && next < hi)) {
      if (!hi_known && !(next < hi)) {
        if (f(hi).x < y) return Solve::kBeyondHi;
        hi_known = true;
      }
      next = 0.5 * (lo + hi);
    } else if (std::fabs(step) <= x_tolerance) {
      *root = next;
      return Solve::kRoot;
    }
    if (next == x) break;
    x = next;
  }
  *root = x;
  return std::fabs(f(x).x - y) <= 1e3 * tolerance ? Solve::kRoot : Solve::kFailed;
}

// Cube root of x > 0 to ~2e-5 relative (an exponent-thirding bit pattern, one Halley step), for
// initial guesses only; several times cheaper than std::cbrt, which showed in profiles.
inline double approx_cbrt(double x) {
  const double t = std::bit_cast<double>(std::bit_cast<uint64_t>(x) / 3 + 0x2a9f7893782da1ceULL);
  const double t3 = t * t * t;
  return t * (t3 + 2.0 * x) / (2.0 * t3 + x);
}

// Appends a phase to `out` unless it is empty.
inline void append(JerkProfile* out, double duration_s, double jerk) {
  if (duration_s > 0) out->phases[out->num_phases++] = {duration_s, jerk};
}

// Appends an acceleration excursion from a_from to rise * min(peak, A) and back to 0 (`rise`, +1
// or -1, the jerk sign towards the peak), with a hold of (peak^2 - A^2)/(J A) at A when the
// unconstrained peak magnitude `peak` exceeds A.
inline void append_excursion(JerkProfile* out, double a_from, double peak, double rise, const Limits& l) {
  const double top = std::min(peak, l.A);
  append(out, std::max(0.0, top - rise * a_from) * l.inv_J, rise * l.J);
  if (peak > l.A) append(out, (peak - l.A) * (peak + l.A) * l.inv_A * l.inv_J, 0.0);
  append(out, top * l.inv_J, -rise * l.J);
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

ProfileStatus plan_to_rest(const JointState& start, double target, const KinematicLimits& limits,
                           JerkProfile* out) {
  const double v0 = start.velocity, a0 = start.acceleration;
  const double v_natural = v0 + 0.5 * a0 * std::fabs(a0) / limits.max_jerk;
  // A start on a limit up to round-off (cruising at V, holding A, or on the approach to either)
  // is planned with that limit widened to the start's value (by 1e-12 at most).
  double V = limits.max_velocity, A = limits.max_acceleration;
  const double v_start = std::max(std::fabs(v0), std::fabs(v_natural));
  if (v_start > V && v_start <= V * (1 + 1e-12)) V = v_start;
  if (std::fabs(a0) > A && std::fabs(a0) <= A * (1 + 1e-12)) A = std::fabs(a0);
  // The selection needs an admissible, finite start; the rest (non-finite input, starts forcing
  // a violation) takes the search.
  if (!(std::fabs(a0) <= A && v_start <= V && std::isfinite(start.position) && std::isfinite(target))) {
    return plan_to_rest_by_search(start, target, limits, out);
  }
  const double J = limits.max_jerk;
  const Limits l{A, J, 1.0 / A, 1.0 / J};
  out->start = start;
  out->num_phases = 0;
  const double J2 = J * J;
  // 1. The stop, the fastest way to v = a = 0: upwards in the frame mirrored by s.
  const double s = v_natural <= 0 ? 1.0 : -1.0;
  const MirroredStart stop_frame = mirrored(start, s, J);
  const double u_stop = std::sqrt(std::max(0.0, stop_frame.c));
  const double X_stop = first_change(stop_frame, u_stop, l).x;
  const double delta = J2 * (target - start.position) - s * X_stop;
  const double scale = J2 * (1.0 + std::fabs(target) + std::fabs(start.position));
  // A target within round-off of the stop takes the stop (the search accepts it too): the time
  // to reach a target d beyond the stop grows like d^(1/3), so round-off would otherwise add a
  // spurious micro-motion.
  if (std::fabs(delta) <= 1e-14 * scale) {
    JerkPhase phases[3];
    const int n = velocity_change(v0, a0, 0.0, A, J, phases);
    for (int i = 0; i < n; ++i) append(out, phases[i].duration_s, phases[i].jerk);
    return ProfileStatus::kOk;
  }
  // 2. Mirror by d so that the target lies beyond the stop, and find the segment of the chain
  //    stop -> [segment 2] -> segment 1 -> cruise that reaches it.
  const double d = delta > 0 ? 1.0 : -1.0;
  const double Y = d * J2 * (target - start.position);
  const MirroredStart m = d == s ? stop_frame : mirrored(start, d, J);
  const double tolerance = 1e-15 * scale;
  const double X_stop_d = d * s * X_stop;
  // Where segment 1 starts: its peaks (u, p) there and the distance.
  double u_lo = 0, p_lo = 0, X_lo = X_stop_d;
  if (d == s) {
    u_lo = u_stop;  // at the stop itself (w = 0)
  } else if (m.a < 0) {
    // After segment 2 (relax the braking acceleration up to r = 0): u = 0, w = v + a|a|/2J. The
    // segment is empty when that velocity is 0 (g = 0: the stop only ramps a to 0).
    const double g = std::max(0.0, -m.c);
    p_lo = std::sqrt(g);
    X_lo = first_change(m, 0.0, l).x + second_change(p_lo, l).x;
    if (g > 0 && Y < X_lo) {
      double r = 0;
      const double guess = m.a * (X_lo - Y) / (X_lo - X_stop_d);
      const auto f = [&](double x) { return relax_then_stop(m, x, l); };
      if (solve_increasing(f, Y, m.a, 0.0, true, guess, 1e-9 * -m.a, tolerance, &r) != Solve::kRoot) {
        return plan_to_rest_by_search(start, target, limits, out);
      }
      append(out, (r - m.a) * l.inv_J, J);
      append_excursion(out, r, std::sqrt(r * r + g), -1.0, l);
      for (int i = 0; i < out->num_phases; ++i) out->phases[i].jerk *= d;
      return ProfileStatus::kOk;
    }
  } else {
    u_lo = m.a;  // at the stop, which ramps a to 0 at w = v + a|a|/2J
    p_lo = std::sqrt(std::max(0.0, m.a * m.a - m.c));
  }
  const double sigma_lo = u_lo + p_lo;
  // 3. Segment 1 up to w = V, or the cruise beyond. (A start whose v + a|a|/2J is V up to
  //    round-off may put the end of the segment before its start: then it is a point.)
  double u_hi = std::sqrt(std::max(0.0, J * V + m.c)), p_hi = std::sqrt(J * V);
  double sigma_hi = u_hi + p_hi;
  if (!(sigma_hi >= sigma_lo)) {
    if (!(sigma_hi >= sigma_lo * (1 - 1e-9))) return plan_to_rest_by_search(start, target, limits, out);
    u_hi = u_lo;
    p_hi = p_lo;
    sigma_hi = sigma_lo;
  }
  double u = 0, p = 0, cruise_s = 0;
  bool hi_known = false;
  const auto cruise = [&] {
    const double X_hi = first_change(m, u_hi, l).x + second_change(p_hi, l).x;
    hi_known = true;
    if (Y < X_hi) return false;
    u = u_hi;
    p = p_hi;
    cruise_s = (Y - X_hi) / (J * p_hi * p_hi);  // at w = p^2 / J
    return true;
  };
  // Guess from the leading term of the distance without holds (exact at rest): X ~ sigma^3 / 4.
  const double guess = approx_cbrt(sigma_lo * sigma_lo * sigma_lo + 4.0 * (Y - X_lo));
  if (!(Y > X_lo)) {
    u = u_lo;
    p = p_lo;
  } else if (!(guess >= sigma_hi && cruise())) {
    double sigma = 0;
    const auto f = [&](double x) { return peak_then_stop(m, x, l); };
    const Solve result =
        solve_increasing(f, Y, sigma_lo, sigma_hi, hi_known, guess, 1e-9 * sigma_hi, tolerance, &sigma);
    if (result == Solve::kFailed || (result == Solve::kBeyondHi && !cruise())) {
      return plan_to_rest_by_search(start, target, limits, out);
    }
    if (result == Solve::kRoot) {
      u = 0.5 * (sigma + m.c / sigma);
      p = std::max(0.0, 0.5 * (sigma - m.c / sigma));
    }
  }
  // 4. The phases, back in the original frame: up to the peak velocity, cruise, down to rest.
  append_excursion(out, m.a, u, 1.0, l);
  append(out, cruise_s, 0.0);
  append_excursion(out, 0.0, p, -1.0, l);
  for (int i = 0; i < out->num_phases; ++i) out->phases[i].jerk *= d;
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

JointState advance(const JerkProfile& profile, ProfileStatus status, const JointState& from, double target,
                   double t) {
  if (status == ProfileStatus::kNonFinite) return from;
  if (profile.duration_s() <= t) return {target, 0.0, 0.0};
  return profile.at(t);
}

ProfileStatus step_towards(JointState* state, double target, double dt, const KinematicLimits& limits) {
  JerkProfile profile;
  const ProfileStatus status = plan_to_rest(*state, target, limits, &profile);
  *state = advance(profile, status, *state, target, dt);
  return status;
}

}  // namespace fluxvla::postprocess
