// Time-optimal jerk-limited motion of one joint to a target at rest (the core of the
// jerk-limited filter, and the fallback generator of the MPC).
//
// Problem: from a start state (position p0 [rad], velocity v0 [rad/s], acceleration a0 [rad/s^2])
// reach (target, 0, 0) in minimum time under |v| <= max_velocity (V), |a| <= max_acceleration (A)
// and |j| <= max_jerk (J), with piecewise-constant jerk. The profile is one of two families:
//   1. velocity change (v0, a0) -> (v_peak, 0)   up to 3 phases: +-J, 0, -+J
//      cruise at v_peak                          only when |v_peak| = V
//      velocity change (v_peak, 0) -> (0, 0)     up to 3 phases
//   2. a0 relaxed part-way towards 0 at full jerk, then a velocity change to rest (UDUD with the
//      first hump cut off).
// These contain Ruckig's UDDU / UDUD / velocity-limited profiles for a target at rest;
// tests/interop compares the durations with Ruckig's time-optimal ones.
//
// Selection (plan_to_rest), closed form up to one monotone scalar equation:
//   * The stop, the fastest way to v = a = 0 (one velocity change), ends at p_stop. Mirror the
//     problem (x -> -x) so that the target lies beyond p_stop.
//   * In that frame the candidates form one chain along which the distance reached and the
//     duration both increase: the stop -> [family 2, relaxing a braking a0 < 0 to r in [a0, 0]; only
//     when v0 + a0|a0|/2J > 0] -> family 1 with v_peak = w from max(0, v0 + a0|a0|/2J) up to V ->
//     the cruise at V. The target is reached at exactly one point of the chain: the distances at the
//     segment ends (closed form) say which segment, and one equation in that segment where.
//   * Distances in closed form (scaled by J^2): with c = a0^2/2 - J v0, k = a0^3/3 - J v0 a0 and
//     the unconstrained acceleration peaks u = sqrt(J w + c), p = sqrt(J w) of the two changes,
//     J^2 x = u^3 - 2 c u + k + p^3 while u, p <= A (a hold at A otherwise: quartic pieces).
//     In sigma = u + p (u^2 - p^2 = c, so u, p = (sigma +- c/sigma)/2) that is the rational
//     sigma^3/4 - c sigma - c^2/(4 sigma) + k: increasing, no square root, smooth at both segment
//     ends. Halley's iteration from the root of sigma^3/4 (exact at rest) converges in ~3
//     evaluations; family 2 likewise in r.
//   * Starts the selection does not cover (non-finite, inadmissible, or a limit exceeded by more
//     than round-off) take plan_to_rest_by_search, the sampled search over both families that the
//     tests compare the selection with (same durations within 1e-10 relative).
//
// Limits are respected by construction when the start state is admissible: |a0| <= A and the
// velocity reached by ramping a0 to zero at full jerk, v0 + a0|a0|/(2J), lies in [-V, V]
// (otherwise a violation is unavoidable; plan_to_rest reports kInadmissibleStart and still returns
// the least-violating profile).
// Real-time: no allocation; a plan costs ~0.15 us (closed form; ~1 us by search).
// Thread-safety: free functions on values.
#pragma once

#include <array>
#include <cstdint>

namespace fluxvla::postprocess {

// Per-joint limits; all > 0 (validated by the options that produce them).
struct KinematicLimits {
  double max_velocity = 5.0;       // rad/s
  double max_acceleration = 20.0;  // rad/s^2
  double max_jerk = 20.0;          // rad/s^3
};

struct JointState {
  double position = 0;      // rad
  double velocity = 0;      // rad/s
  double acceleration = 0;  // rad/s^2
};

struct JerkPhase {
  double duration_s = 0;
  double jerk = 0;  // rad/s^3, constant over the phase
};

enum class ProfileStatus {
  kOk,
  kInadmissibleStart,  // the start state forces a limit violation (reported, profile still usable)
  kNonFinite,          // NaN/inf input; the profile holds the start position
};

const char* to_string(ProfileStatus status);

// A piecewise-constant-jerk trajectory from `start`.
struct JerkProfile {
  JointState start;
  std::array<JerkPhase, 7> phases{};
  int num_phases = 0;

  double duration_s() const;
  // State at time t >= 0 after start; beyond the end, the final state held.
  JointState at(double t) const;
  JointState end() const;
};

// Integrates one constant-jerk interval of length t.
inline JointState integrate(const JointState& s, double jerk, double t) {
  return {s.position + t * (s.velocity + t * (0.5 * s.acceleration + t * jerk / 6.0)),
          s.velocity + t * (s.acceleration + 0.5 * t * jerk), s.acceleration + t * jerk};
}

// Plans the time-optimal profile from `start` to (target, 0, 0). `out` receives the profile.
ProfileStatus plan_to_rest(const JointState& start, double target, const KinematicLimits& limits,
                           JerkProfile* out);

// The same plan by sampling both families over their whole parameter ranges and refining every
// sign change (no closed-form selection): the reference the tests compare plan_to_rest with, and
// what plan_to_rest itself runs for the starts its selection does not cover (non-finite,
// inadmissible, or on a limit up to round-off). Same contract, ~1 us per plan.
ProfileStatus plan_to_rest_by_search(const JointState& start, double target, const KinematicLimits& limits,
                                     JerkProfile* out);

// Whether plan_to_rest can honour every limit from `start` (see the header comment).
bool is_admissible_start(const JointState& start, const KinematicLimits& limits, double tolerance = 1e-9);

}  // namespace fluxvla::postprocess

namespace fluxvla::postprocess {

// Brakes to v = a = 0 as fast as possible (the position where it stops is free).
void plan_stop(const JointState& start, const KinematicLimits& limits, JerkProfile* out);

// The state t after the start `from` of `profile`, planned by plan_to_rest towards `target` with
// `status`: exactly (target, 0, 0) once the profile is over, `from` itself when the plan failed
// (kNonFinite).
JointState advance(const JerkProfile& profile, ProfileStatus status, const JointState& from, double target,
                   double t);

// Advances `state` by dt along the time-optimal profile to (target, 0, 0) (plan_to_rest, then
// advance): lands exactly on the target when the profile is shorter than dt. Returns the planner's
// status.
ProfileStatus step_towards(JointState* state, double target, double dt, const KinematicLimits& limits);

}  // namespace fluxvla::postprocess
