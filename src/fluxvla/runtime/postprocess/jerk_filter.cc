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
  compression_.assign(num_joints(), 1.0);
  settled_.assign(num_joints(), 1);
}

void JerkLimitedFilter::process_joint(const JointSegment& seg, JointReport* report) {
  const KinematicLimits& lim = limits()[seg.slot];
  const double dt = seg.period_s;
  report->status = is_admissible_start(seg.initial, lim) ? JointStatus::kOk : JointStatus::kInadmissibleStart;
  const int L = seg.length;
  // A one-row segment (a stitch leaving only the initial row) has nothing to compress.
  const bool settle = common().mode == ExecutionMode::kSettle && options_.settle_steps > 0 && L > 1;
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
  // Settle: run in the compressed time frame (see the header) and resample on the way. Row i lies
  // tau = i c periods into the run: k = floor(tau) steps, then frac = tau - k of a period along the
  // plan from the state after k steps towards target(k + 1). That is the plan step k + 1 of the
  // run makes anyway (same state, target and limits), so one plan serves both and no state of
  // the run needs keeping.
  const int E = static_cast<int>(options_.settle_steps);
  const double c = static_cast<double>(L - 1 + E) / static_cast<double>(L - 1);
  const KinematicLimits slow{lim.max_velocity / c, lim.max_acceleration / (c * c),
                             lim.max_jerk / (c * c * c)};
  const int last = L + E - 1;
  auto target = [&](int k) { return seg.reference[std::min(k, L - 1)]; };
  auto write_row = [&](int i, const JointState& s) {
    seg.out_q[i] = s.position;
    seg.out_v[i] = s.velocity * c;
    seg.out_a[i] = s.acceleration * c * c;
  };
  // The step of the run row i falls into (rows past the run's end hold its end state).
  auto row_step = [&](int i, double* frac) {
    const double tau = i * c;
    const int k = static_cast<int>(std::floor(tau + 1e-12));
    *frac = tau - k;
    return std::min(k, last);
  };
  JointState s{seg.initial.position, seg.initial.velocity / c, seg.initial.acceleration / (c * c)};
  JerkProfile profile;
  int row = 0;
  double frac = 0;
  for (int k = 0; k < last; ++k) {
    const ProfileStatus status = plan_to_rest(s, target(k + 1), slow, &profile);
    for (; row < L && row_step(row, &frac) == k; ++row) {
      write_row(row, frac > 1e-12 ? advance(profile, status, s, target(k + 1), frac * dt) : s);
    }
    s = advance(profile, status, s, target(k + 1), dt);
  }
  for (; row < L; ++row) write_row(row, s);
  // Row 0 is the initial state by construction; remove the round-off of the division.
  seg.out_v[0] = seg.initial.velocity;
  seg.out_a[0] = seg.initial.acceleration;
  report->iterations = L - 1 + E;
  compression_[seg.slot] = c;
  settled_[seg.slot] = s.velocity == 0.0 && s.acceleration == 0.0 && s.position == seg.reference[L - 1];
}

}  // namespace fluxvla::postprocess
