#include "fluxvla/runtime/postprocess/post_process_report.h"

#include <fmt/format.h>

namespace fluxvla::postprocess {

const char* to_string(JointStatus status) {
  switch (status) {
    case JointStatus::kOk: return "ok";
    case JointStatus::kMaxIterations: return "max_iterations";
    case JointStatus::kInfeasible: return "infeasible";
    case JointStatus::kNumericalFailure: return "numerical_failure";
    case JointStatus::kNonFiniteInput: return "non_finite_input";
    case JointStatus::kInadmissibleStart: return "inadmissible_start";
    case JointStatus::kLimitViolation: return "limit_violation";
  }
  return "unknown";
}

const char* to_string(FallbackKind kind) {
  switch (kind) {
    case FallbackKind::kNone: return "none";
    case FallbackKind::kClampedReference: return "clamped_reference";
    case FallbackKind::kHold: return "hold";
  }
  return "unknown";
}

const char* to_string(StitchOutcome outcome) {
  switch (outcome) {
    case StitchOutcome::kDisabled: return "disabled";
    case StitchOutcome::kNoPrevious: return "no_previous";
    case StitchOutcome::kNotCovered: return "not_covered";
    case StitchOutcome::kStitched: return "stitched";
  }
  return "unknown";
}

std::string PostProcessReport::summary() const {
  std::string s = fmt::format("stitch={}({}) fallbacks={}", to_string(stitch), stitch_rows, num_fallbacks);
  if (settle_compression != 1.0) {  // settle mode with an extension
    s += fmt::format(" settle_compression={:.4f} settled={}", settle_compression, settled);
  }
  for (const JointReport& j : joints) {
    if (j.status == JointStatus::kOk && j.fallback == FallbackKind::kNone) {
      if (j.terminal_viability_relaxed) s += fmt::format(" [ch{}: terminal viability relaxed]", j.channel);
      continue;
    }
    s += fmt::format(" [ch{}: {} -> {}, max_limit_ratio={:.6f}]", j.channel, to_string(j.status),
                     to_string(j.fallback), j.max_limit_ratio);
  }
  return s;
}

}  // namespace fluxvla::postprocess
