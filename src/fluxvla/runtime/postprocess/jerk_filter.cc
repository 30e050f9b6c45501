#include "fluxvla/runtime/postprocess/jerk_filter.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

namespace fluxvla::postprocess {

void JerkLimitedFilter::Options::validate() const {
  validate_common();
  if (settle_steps < 0 || settle_steps > 100000) {
    throw ConfigError(fmt::format("settle_steps = {}: must be in [0, 100000]", settle_steps));
  }
}

JerkLimitedFilter::JerkLimitedFilter(Options options, const BuildContext& ctx, TrajectoryLayout layout)
    : JointwisePostProcessor(options, ctx.path, layout), options_(std::move(options)) {
  extended_.resize(static_cast<size_t>(num_joints()) * (layout.horizon + options_.settle_steps));
  compression_.assign(num_joints(), 1.0);
  settled_.assign(num_joints(), 1);
}

void JerkLimitedFilter::process_joint(const JointSegment& seg, JointReport* report) {
  const KinematicLimits& lim = limits()[seg.slot];
  const double dt = seg.period_s;
  report->status = is_admissible_start(seg.initial, lim) ? JointStatus::kOk : JointStatus::kInadmissibleStart;
  const int L = seg.length;
  const bool settle = common().mode == ExecutionMode::kSettle && options_.settle_steps > 0;
  if (!settle) {
    JointState s = seg.initial;
    seg.out_q[0] = s.position;
    seg.out_v[0] = s.velocity;
    seg.out_a[0] = s.acceleration;
    for (int t = 1; t < L; ++t) {
      step_towards(&s, seg.reference[t], dt, lim);
      seg.out_q[t] = s.position;
      seg.out_v[t] = s.velocity;
      seg.out_a[t] = s.acceleration;
    }
    report->iterations = L - 1;
    compression_[seg.slot] = 1.0;
    settled_[seg.slot] = s.velocity == 0.0 && s.acceleration == 0.0 && s.position == seg.reference[L - 1];
    return;
  }
  // Settle: run in the compressed time frame (see the header), then resample.
  const int E = static_cast<int>(options_.settle_steps);
  const double c = static_cast<double>(L - 1 + E) / static_cast<double>(L - 1);
  const KinematicLimits slow{lim.max_velocity / c, lim.max_acceleration / (c * c),
                             lim.max_jerk / (c * c * c)};
  JointState* ext = &extended_[static_cast<size_t>(seg.slot) * (layout().horizon + E)];
  auto target = [&](int k) { return seg.reference[std::min(k, L - 1)]; };
  ext[0] = {seg.initial.position, seg.initial.velocity / c, seg.initial.acceleration / (c * c)};
  for (int k = 1; k < L + E; ++k) {
    ext[k] = ext[k - 1];
    step_towards(&ext[k], target(k), dt, slow);
  }
  for (int i = 0; i < L; ++i) {
    const double tau = i * c;
    int k = static_cast<int>(std::floor(tau + 1e-12));
    double frac = tau - k;
    if (k >= L + E - 1) {
      k = L + E - 1;
      frac = 0;
    }
    JointState s = ext[k];
    if (frac > 1e-12) step_towards(&s, target(k + 1), frac * dt, slow);
    seg.out_q[i] = s.position;
    seg.out_v[i] = s.velocity * c;
    seg.out_a[i] = s.acceleration * c * c;
  }
  // Row 0 is the initial state by construction; remove the round-off of the division.
  seg.out_v[0] = seg.initial.velocity;
  seg.out_a[0] = seg.initial.acceleration;
  const JointState& last = ext[L + E - 1];
  report->iterations = L - 1 + E;
  compression_[seg.slot] = c;
  settled_[seg.slot] =
      last.velocity == 0.0 && last.acceleration == 0.0 && last.position == seg.reference[L - 1];
}

}  // namespace fluxvla::postprocess
