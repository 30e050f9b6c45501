#include "fluxvla/runtime/postprocess/jointwise_post_processor.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "fluxvla/core/check.h"
#include "fluxvla/core/error.h"

namespace fluxvla::postprocess {

JointwisePostProcessor::JointwisePostProcessor(const CommonPostProcessOptions& common,
                                               const std::string& path, TrajectoryLayout layout)
    : common_(common), layout_(layout) {
  common_.validate_common();  // parse_options already ran it; cheap, and protects direct construction
  common_.check_layout(path, layout.horizon, layout.action_dim);
  channels_ = common_.channels(layout.action_dim);
  for (size_t i = 0; i < channels_.size(); ++i) limits_.push_back(common_.limits(i));
  if (common_.num_threads > 1)
    pool_ = std::make_unique<ThreadPool>(static_cast<size_t>(common_.num_threads - 1));
  const size_t n = channels_.size() * static_cast<size_t>(layout.horizon);
  ref_cols_.assign(n, 0.0);
  q_cols_.assign(n, 0.0);
  v_cols_.assign(n, 0.0);
  a_cols_.assign(n, 0.0);
  previous_ = Trajectory::zeros(layout.horizon, layout.action_dim, 0.0, 1.0, true);
  report_.joints.resize(channels_.size());
  for (size_t i = 0; i < channels_.size(); ++i) report_.joints[i].channel = channels_[i];
}

void JointwisePostProcessor::reset() {
  has_previous_ = false;
  has_full_ = has_stitched_ = false;
}

void JointwisePostProcessor::fill_fallback(const JointSegment& seg, FallbackKind kind) {
  const KinematicLimits& lim = limits_[seg.slot];
  JointState s = seg.initial;
  seg.out_q[0] = s.position;
  seg.out_v[0] = s.velocity;
  seg.out_a[0] = s.acceleration;
  JerkProfile stop;
  if (kind == FallbackKind::kHold) plan_stop(s, lim, &stop);
  for (int t = 1; t < seg.length; ++t) {
    if (kind == FallbackKind::kHold) {
      s = stop.at(t * seg.period_s);
    } else {
      const double target = std::isfinite(seg.reference[t]) ? seg.reference[t] : s.position;
      step_towards(&s, target, seg.period_s, lim);
    }
    seg.out_q[t] = s.position;
    seg.out_v[t] = s.velocity;
    seg.out_a[t] = s.acceleration;
  }
}

void JointwisePostProcessor::run_joint(int slot, const Trajectory& reference, int64_t first_row,
                                       int warm_shift) {
  const int64_t H = layout_.horizon;
  const size_t base = static_cast<size_t>(slot) * H + first_row;
  JointSegment seg;
  seg.slot = slot;
  seg.length = static_cast<int>(H - first_row);
  seg.period_s = reference.period_s;
  seg.reference = &ref_cols_[base];
  seg.initial = {q_cols_[base], v_cols_[base], a_cols_[base]};
  seg.warm_shift = warm_shift;
  seg.out_q = &q_cols_[base];
  seg.out_v = &v_cols_[base];
  seg.out_a = &a_cols_[base];
  JointReport& rep = report_.joints[slot];
  rep.status = JointStatus::kOk;
  rep.fallback = FallbackKind::kNone;
  rep.iterations = 0;
  rep.max_limit_ratio = 0;
  rep.terminal_viability_relaxed = false;

  const bool initial_finite = std::isfinite(seg.initial.position) && std::isfinite(seg.initial.velocity) &&
                              std::isfinite(seg.initial.acceleration);
  bool reference_finite = true;
  for (int t = 0; t < seg.length; ++t) reference_finite = reference_finite && std::isfinite(seg.reference[t]);
  if (!initial_finite) {
    // No safe command exists without a finite position: pass the reference through and report.
    rep.status = JointStatus::kNonFiniteInput;
    for (int t = 0; t < seg.length; ++t) {
      seg.out_q[t] = seg.reference[t];
      seg.out_v[t] = seg.out_a[t] = 0.0;
    }
    rep.max_limit_ratio = std::numeric_limits<double>::infinity();
    return;
  }
  if (!reference_finite) {
    rep.status = JointStatus::kNonFiniteInput;
    rep.fallback = FallbackKind::kHold;
    fill_fallback(seg, FallbackKind::kHold);
  } else {
    process_joint(seg, &rep);
    if (rep.status != JointStatus::kOk && rep.status != JointStatus::kInadmissibleStart) {
      rep.fallback = common_.fallback;
      fill_fallback(seg, common_.fallback);
    }
  }
  // Verify the output segment (including the step from the stitch boundary).
  const KinematicLimits& lim = limits_[slot];
  auto ratio = [&] {
    double r = 0;
    for (int t = 1; t < seg.length; ++t) {
      r = std::max(r, std::fabs(seg.out_v[t]) / lim.max_velocity);
      r = std::max(r, std::fabs(seg.out_a[t]) / lim.max_acceleration);
      r = std::max(r, std::fabs(seg.out_a[t] - seg.out_a[t - 1]) / seg.period_s / lim.max_jerk);
    }
    return r;
  };
  rep.max_limit_ratio = ratio();
  if (rep.max_limit_ratio > 1.0 + common_.limit_tolerance && rep.fallback == FallbackKind::kNone &&
      rep.status == JointStatus::kOk) {
    rep.status = JointStatus::kLimitViolation;
    rep.fallback = common_.fallback;
    fill_fallback(seg, common_.fallback);
    rep.max_limit_ratio = ratio();
  }
}

const PostProcessReport& JointwisePostProcessor::process(const Trajectory& reference, Trajectory* out) {
  reference.check_layout("post-processing input");
  const int64_t H = layout_.horizon, D = layout_.action_dim;
  if (reference.horizon != H || reference.dim != D) {
    throw InvalidArgument(
        fmt::format("post-processing input: trajectory [{}, {}] does not match the configured "
                    "layout [horizon {}, action_dim {}]",
                    reference.horizon, reference.dim, H, D));
  }
  FLUXVLA_DEMAND(out != nullptr);
  ++num_calls_;
  // Discrete channels (and defaults of the continuous ones) come straight from the input.
  out->reshape(H, D, true);
  out->start_time_s = reference.start_time_s;
  out->period_s = reference.period_s;
  const size_t n = static_cast<size_t>(H * D);
  for (size_t i = 0; i < n; ++i) {
    out->positions[i] = reference.positions[i];
    out->velocities[i] = reference.has_velocities() ? reference.velocities[i] : 0.0;
    out->accelerations[i] = reference.has_accelerations() ? reference.accelerations[i] : 0.0;
  }

  const int64_t S = common_.stitch_steps;
  StitchOutcome stitch = StitchOutcome::kDisabled;
  if (S > 0) {
    if (!has_previous_) {
      stitch = StitchOutcome::kNoPrevious;
    } else {
      const double eps = 1e-9 * reference.period_s;
      const bool covered = reference.time_at(0) >= previous_.start_time_s - eps &&
                           reference.time_at(S - 1) <= previous_.end_time_s() + eps;
      stitch = covered ? StitchOutcome::kStitched : StitchOutcome::kNotCovered;
    }
  }
  const bool stitched = stitch == StitchOutcome::kStitched;
  const int64_t first_row = stitched ? S - 1 : 0;
  for (size_t slot = 0; slot < channels_.size(); ++slot) {
    const int64_t c = channels_[slot];
    double* ref_col = &ref_cols_[slot * H];
    for (int64_t t = 0; t < H; ++t) ref_col[t] = reference.position(t, c);
    if (stitched) {
      for (int64_t t = 0; t < S; ++t) {
        const SampledState s = sample_linear(previous_, c, reference.time_at(t));
        q_cols_[slot * H + t] = s.position;
        v_cols_[slot * H + t] = s.velocity;
        a_cols_[slot * H + t] = s.acceleration;
      }
    } else {
      q_cols_[slot * H] = reference.position(0, c);
      v_cols_[slot * H] = reference.velocity(0, c);
      a_cols_[slot * H] = reference.acceleration(0, c);
    }
  }
  // Warm start: how many periods later this segment starts than the last one of the same length.
  const double seg_start = reference.time_at(first_row);
  bool& has_last = stitched ? has_stitched_ : has_full_;
  double& last_start = stitched ? last_start_stitched_ : last_start_full_;
  int warm_shift = -1;
  if (has_last) {
    const double steps = std::round((seg_start - last_start) / reference.period_s);
    if (steps >= 0 && steps < static_cast<double>(H)) warm_shift = static_cast<int>(steps);
  }
  has_last = true;
  last_start = seg_start;

  auto body = [&](size_t slot) { run_joint(static_cast<int>(slot), reference, first_row, warm_shift); };
  if (pool_) {
    pool_->parallel_for(channels_.size(), body);
  } else {
    for (size_t slot = 0; slot < channels_.size(); ++slot) body(slot);
  }

  report_.stitch = stitch;
  report_.stitch_rows = stitched ? S : 0;
  report_.num_fallbacks = 0;
  report_.settle_compression = 1.0;
  report_.settled = true;
  for (size_t slot = 0; slot < channels_.size(); ++slot) {
    const int64_t c = channels_[slot];
    for (int64_t t = 0; t < H; ++t) {
      out->positions[t * D + c] = q_cols_[slot * H + t];
      out->velocities[t * D + c] = v_cols_[slot * H + t];
      out->accelerations[t * D + c] = a_cols_[slot * H + t];
    }
    if (report_.joints[slot].fallback != FallbackKind::kNone) ++report_.num_fallbacks;
    report_.settle_compression =
        std::max(report_.settle_compression, settle_compression(static_cast<int>(slot)));
    report_.settled = report_.settled && settled(static_cast<int>(slot));
  }
  total_fallbacks_ += report_.num_fallbacks;
  previous_.start_time_s = out->start_time_s;
  previous_.period_s = out->period_s;
  previous_.positions = out->positions;  // same size: copies without allocating
  previous_.velocities = out->velocities;
  previous_.accelerations = out->accelerations;
  has_previous_ = true;
  return report_;
}

}  // namespace fluxvla::postprocess
