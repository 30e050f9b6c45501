// Trajectory: the timestamped joint-space trajectory that post-processing consumes and returns.
//
// Layout: row-major [horizon, dim] doubles; row t is the command for time
// start_time_s + t * period_s (seconds, the runner's monotonic clock). Units are the action's
// robot units (rad for revolute joints); velocities in units/s, accelerations in units/s^2.
// velocities / accelerations are either empty (unknown) or [horizon, dim].
// Thread-safety: a value type.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace fluxvla::postprocess {

struct Trajectory {
  int64_t horizon = 0;
  int64_t dim = 0;
  double start_time_s = 0.0;
  double period_s = 0.0;
  std::vector<double> positions;      // [horizon * dim]
  std::vector<double> velocities;     // empty or [horizon * dim]
  std::vector<double> accelerations;  // empty or [horizon * dim]

  // Zero-filled trajectory of the given shape, with derivative channels when asked.
  static Trajectory zeros(int64_t horizon, int64_t dim, double start_time_s, double period_s,
                          bool with_derivatives);

  double time_at(int64_t row) const { return start_time_s + static_cast<double>(row) * period_s; }
  double end_time_s() const { return time_at(horizon - 1); }
  bool has_velocities() const { return !velocities.empty(); }
  bool has_accelerations() const { return !accelerations.empty(); }
  double position(int64_t row, int64_t d) const { return positions[row * dim + d]; }
  double velocity(int64_t row, int64_t d) const {
    return velocities.empty() ? 0.0 : velocities[row * dim + d];
  }
  double acceleration(int64_t row, int64_t d) const {
    return accelerations.empty() ? 0.0 : accelerations[row * dim + d];
  }

  // Reshapes to [horizon, dim] with derivative channels; keeps capacity, so it does not allocate
  // when the trajectory already had at least this size.
  void reshape(int64_t new_horizon, int64_t new_dim, bool with_derivatives);

  // Throws InvalidArgument naming `what` when the sizes disagree, horizon < 1, dim < 1, the period
  // is not > 0 or a time is not finite. Values themselves may be NaN (reported by processors).
  void check_layout(std::string_view what) const;
};

// Linear interpolation of channel `d` of `traj` at time `t` (clamped to the trajectory's span):
// position, velocity, acceleration (0 where a channel is absent). Linear interpolation is exact
// for trajectories from the Euler triple integrator the MPC uses (see joint_qp.h).
struct SampledState {
  double position = 0, velocity = 0, acceleration = 0;
};
SampledState sample_linear(const Trajectory& traj, int64_t d, double t);

}  // namespace fluxvla::postprocess
