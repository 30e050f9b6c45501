#include "fluxvla/runtime/postprocess/trajectory.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::postprocess {

Trajectory Trajectory::zeros(int64_t horizon, int64_t dim, double start_time_s, double period_s,
                             bool with_derivatives) {
  Trajectory t;
  t.start_time_s = start_time_s;
  t.period_s = period_s;
  t.reshape(horizon, dim, with_derivatives);
  return t;
}

void Trajectory::reshape(int64_t new_horizon, int64_t new_dim, bool with_derivatives) {
  horizon = new_horizon;
  dim = new_dim;
  const size_t n = static_cast<size_t>(std::max<int64_t>(0, new_horizon * new_dim));
  positions.resize(n);
  velocities.resize(with_derivatives ? n : 0);
  accelerations.resize(with_derivatives ? n : 0);
}

void Trajectory::check_layout(std::string_view what) const {
  if (horizon < 1 || dim < 1) {
    throw InvalidArgument(fmt::format("{}: empty trajectory (horizon {}, dim {})", what, horizon, dim));
  }
  const size_t n = static_cast<size_t>(horizon * dim);
  if (positions.size() != n) {
    throw InvalidArgument(fmt::format("{}: positions has {} values, expected horizon {} x dim {}", what,
                                      positions.size(), horizon, dim));
  }
  if (!velocities.empty() && velocities.size() != n) {
    throw InvalidArgument(
        fmt::format("{}: velocities has {} values, expected {} (or none)", what, velocities.size(), n));
  }
  if (!accelerations.empty() && accelerations.size() != n) {
    throw InvalidArgument(
        fmt::format("{}: accelerations has {} values, expected {} (or none)", what, accelerations.size(), n));
  }
  if (!(period_s > 0) || !std::isfinite(period_s)) {
    throw InvalidArgument(fmt::format("{}: period_s = {}: must be > 0 and finite", what, period_s));
  }
  if (!std::isfinite(start_time_s)) {
    throw InvalidArgument(fmt::format("{}: start_time_s = {}: must be finite", what, start_time_s));
  }
}

SampledState sample_linear(const Trajectory& traj, int64_t d, double t) {
  const double u =
      std::clamp((t - traj.start_time_s) / traj.period_s, 0.0, static_cast<double>(traj.horizon - 1));
  const int64_t i = std::min<int64_t>(static_cast<int64_t>(std::floor(u)), traj.horizon - 1);
  const int64_t k = std::min<int64_t>(i + 1, traj.horizon - 1);
  const double f = u - static_cast<double>(i);
  auto lerp = [&](double a, double b) { return a + f * (b - a); };
  SampledState s;
  s.position = lerp(traj.position(i, d), traj.position(k, d));
  s.velocity = lerp(traj.velocity(i, d), traj.velocity(k, d));
  s.acceleration = lerp(traj.acceleration(i, d), traj.acceleration(k, d));
  return s;
}

}  // namespace fluxvla::postprocess
