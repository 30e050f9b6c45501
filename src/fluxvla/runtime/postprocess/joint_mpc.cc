#include "fluxvla/runtime/postprocess/joint_mpc.h"

#include <cmath>

#include <fmt/format.h>

namespace fluxvla::postprocess {

void JointMpc::Options::validate() const {
  validate_common();
  auto positive = [](const char* key, double value) {
    if (!(value > 0) || !std::isfinite(value))
      throw ConfigError(fmt::format("{} = {}: must be > 0", key, value));
  };
  positive("tracking_weight", tracking_weight);
  positive("regularization", regularization);
  for (const auto& [key, value] :
       {std::pair<const char*, std::optional<double>>{"terminal_weight", terminal_weight},
        {"stop_weight", stop_weight}}) {
    if (value && (!(*value >= 0) || !std::isfinite(*value))) {
      throw ConfigError(fmt::format("{} = {}: must be >= 0", key, *value));
    }
  }
  if (period_s) positive("period_s", *period_s);
  if (max_iterations < 1) throw ConfigError(fmt::format("max_iterations = {}: must be >= 1", max_iterations));
  if (!(tolerance > 0) || !(tolerance < 1))
    throw ConfigError(fmt::format("tolerance = {}: must be in (0, 1)", tolerance));
}

MpcWeights JointMpc::Options::weights() const {
  const double settle_default = mode == ExecutionMode::kSettle ? 1.0 : 0.0;
  return {tracking_weight, regularization, terminal_weight.value_or(settle_default),
          stop_weight.value_or(settle_default), viable_terminal_state};
}

JointMpc::JointMpc(Options options, const BuildContext& ctx, TrajectoryLayout layout)
    : JointwisePostProcessor(options, ctx.path, layout), options_(std::move(options)) {
  full_.resize(num_joints());
  stitched_.resize(num_joints());
  infos_.resize(num_joints());
  if (options_.period_s) {
    for (int slot = 0; slot < num_joints(); ++slot) {
      solver_for(slot, static_cast<int>(layout.horizon), *options_.period_s);
      if (options_.stitch_steps > 0) {
        solver_for(slot, static_cast<int>(layout.horizon - options_.stitch_steps + 1), *options_.period_s);
      }
    }
  }
}

JointQp* JointMpc::solver_for(int slot, int length, double period_s) {
  auto& slot_ptr = length == layout().horizon ? full_[slot] : stitched_[slot];
  if (!slot_ptr || slot_ptr->horizon() != length ||
      std::fabs(slot_ptr->dt() - period_s) > 1e-12 * std::max(1.0, period_s)) {
    InteriorPointSettings settings;
    settings.max_iterations = static_cast<int>(options_.max_iterations);
    settings.tolerance = options_.tolerance;
    slot_ptr = std::make_unique<JointQp>(length, period_s, options_.weights(), limits()[slot], settings);
  }
  return slot_ptr.get();
}

void JointMpc::process_joint(const JointSegment& seg, JointReport* report) {
  JointQp* qp = solver_for(seg.slot, seg.length, seg.period_s);
  const QpInfo info = qp->solve(seg.reference, seg.initial, options_.warm_start ? seg.warm_shift : -1);
  infos_[seg.slot] = info;
  report->iterations = info.iterations;
  report->terminal_viability_relaxed = info.terminal_viability_relaxed;
  switch (info.status) {
    case QpStatus::kSolved: report->status = JointStatus::kOk; break;
    case QpStatus::kMaxIterations: report->status = JointStatus::kMaxIterations; break;
    case QpStatus::kPrimalInfeasible: report->status = JointStatus::kInfeasible; break;
    case QpStatus::kNonFinite: report->status = JointStatus::kNonFiniteInput; break;
    case QpStatus::kNumericalFailure: report->status = JointStatus::kNumericalFailure; break;
  }
  for (int t = 0; t < seg.length; ++t) {
    seg.out_q[t] = qp->q()[t];
    seg.out_v[t] = qp->v()[t];
    seg.out_a[t] = qp->a()[t];
  }
}

}  // namespace fluxvla::postprocess
