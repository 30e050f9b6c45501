// What one post-processing call did: per-joint status (convergence, fallback and why), stitching
// outcome and limit verification. Status, not errors (STYLE.md 11): process() returns it for
// every call; exceptions are only for misuse (wrong layout).
// The report is preallocated by the processor (one entry per processed joint) and overwritten by
// each call; summary() allocates and is meant for logs and the CLI.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace fluxvla::postprocess {

enum class JointStatus {
  kOk,
  kMaxIterations,      // MPC: solver did not reach its tolerance -> fallback
  kInfeasible,         // MPC: limits cannot hold from the initial state -> fallback
  kNumericalFailure,   // MPC: solver breakdown -> fallback
  kNonFiniteInput,     // NaN/inf in the reference or initial state -> hold fallback
  kInadmissibleStart,  // the initial state already forces a violation (reported, best effort)
  kLimitViolation,     // output verification found a limit exceeded beyond tolerance -> fallback
};
const char* to_string(JointStatus status);

enum class FallbackKind {
  kNone,
  kClampedReference,  // the reference passed through the jerk-limited generator (v/a/j clamped)
  kHold,              // brake to rest at the initial position within the limits
};
const char* to_string(FallbackKind kind);

enum class StitchOutcome {
  kDisabled,    // stitch_steps = 0
  kNoPrevious,  // first call or after reset()
  kNotCovered,  // the previous trajectory does not span the new chunk's first S timestamps
  kStitched,
};
const char* to_string(StitchOutcome outcome);

struct JointReport {
  int64_t channel = -1;  // action channel index
  JointStatus status = JointStatus::kOk;
  FallbackKind fallback = FallbackKind::kNone;
  int iterations = 0;                       // solver iterations (MPC) or generator steps (filter)
  double max_limit_ratio = 0;               // max over the output of |v|/V, |a|/A, |finite-difference jerk|/J
  bool terminal_viability_relaxed = false;  // MPC: solved without the terminal viability box
};

struct PostProcessReport {
  std::vector<JointReport> joints;
  StitchOutcome stitch = StitchOutcome::kDisabled;
  int64_t stitch_rows = 0;          // rows copied from the previous trajectory
  int64_t num_fallbacks = 0;        // joints that fell back in this call
  double settle_compression = 1.0;  // settle mode (filter): time compression applied, >= 1
  bool settled = true;              // settle mode: every joint at rest at the end

  bool ok() const { return num_fallbacks == 0; }
  // "stitch=stitched(5) fallbacks=1 [ch3: max_iterations -> clamped_reference] ..." (allocates).
  std::string summary() const;
};

}  // namespace fluxvla::postprocess
