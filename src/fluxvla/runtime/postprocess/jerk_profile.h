// Time-optimal jerk-limited motion of one joint to a target at rest (the core of the
// jerk-limited filter, and the fallback generator of the MPC).
//
// Problem: from a start state (position p0 [rad], velocity v0 [rad/s], acceleration a0 [rad/s^2])
// reach (target, 0, 0) in minimum time under |v| <= max_velocity, |a| <= max_acceleration and
// |j| <= max_jerk, with piecewise-constant jerk. The profile is built as
//   velocity change (v0, a0) -> (v_peak, 0)   up to 3 phases: +-J, 0, -+J
//   cruise at v_peak                          only when |v_peak| = max_velocity
//   velocity change (v_peak, 0) -> (0, 0)     up to 3 phases
// with v_peak found by a bracketed root search on the travelled distance. This family contains
// Ruckig's UDDU / velocity-limited profiles for a target at rest; tests/interop compares the
// durations with Ruckig's time-optimal ones.
//
// Limits are respected by construction when the start state is admissible: |a0| <= A and the
// velocity reached by ramping a0 to zero at full jerk, v0 + a0|a0|/(2J), lies in [-V, V]
// (otherwise a violation is unavoidable; plan() reports kInadmissibleStart and still returns the
// least-violating profile).
// Real-time: no allocation; a plan costs a few microseconds at most (one root search).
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

// Advances `state` by dt along the time-optimal profile to (target, 0, 0); lands exactly on the
// target when the profile is shorter than dt. Returns the planner's status.
ProfileStatus step_towards(JointState* state, double target, double dt, const KinematicLimits& limits);

}  // namespace fluxvla::postprocess
