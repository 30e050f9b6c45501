// JointwisePostProcessor: the part of JointMpc and JerkLimitedFilter that does not depend on the
// backend: layout and timing checks, continuous/discrete channel split, stitching, the initial
// state, fallbacks, output limit verification and the report. Backends implement process_joint()
// for one joint's reference segment; joints run in parallel on a thread pool.
//
// One call, per continuous joint (S = stitch_steps):
//   stitched (previous trajectory spans the new chunk's first S timestamps):
//     rows 0..S-1   = previous trajectory sampled (linear) at those timestamps
//     rows S-1..H-1 = backend(reference rows S-1..H-1, initial = row S-1 of the prefix)
//   otherwise:
//     rows 0..H-1   = backend(reference, initial = (q_ref[0], v_ref[0] or 0, a_ref[0] or 0))
// Row S-1 is shared, so position, velocity and acceleration are continuous at the boundary and
// the step into the suffix obeys the jerk limit. After the backend, every output row is checked
// against the limits (|v|, |a|, finite-difference jerk); a violation beyond limit_tolerance or a
// backend failure replaces that joint's segment by the fallback and is reported.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "fluxvla/core/thread_pool.h"
#include "fluxvla/runtime/postprocess/jerk_profile.h"
#include "fluxvla/runtime/postprocess/post_process_options.h"
#include "fluxvla/runtime/postprocess/post_processor.h"

namespace fluxvla::postprocess {

// One joint's segment handed to a backend. Arrays have `length` entries; out_* index 0 must be
// the initial state.
struct JointSegment {
  int slot = 0;    // joint position in channels()
  int length = 0;  // rows in the segment (H, or H - S + 1 when stitched)
  double period_s = 0;
  const double* reference = nullptr;  // positions [length]
  JointState initial;
  int warm_shift = -1;  // steps since this segment length was last solved (-1: no warm start)
  double* out_q = nullptr;
  double* out_v = nullptr;
  double* out_a = nullptr;
};

class JointwisePostProcessor : public PostProcessor {
 public:
  const PostProcessReport& process(const Trajectory& reference, Trajectory* out) final;
  void reset() override;
  const TrajectoryLayout& layout() const final { return layout_; }
  // Calls and fallbacks since construction (diagnostics counters, STYLE.md 12).
  int64_t num_calls() const { return num_calls_; }
  int64_t num_fallbacks() const { return total_fallbacks_; }
  // The continuous channels (action columns) this processor solves, and the limits it enforces on
  // each of them (per-joint, after broadcasting a one-value list), in the same order.
  const std::vector<int64_t>& channels() const { return channels_; }
  const std::vector<KinematicLimits>& limits() const { return limits_; }

 protected:
  // Validates `common` against `layout` (throws ConfigError naming `path`) and preallocates.
  JointwisePostProcessor(const CommonPostProcessOptions& common, const std::string& path,
                         TrajectoryLayout layout);

  // Backend hook: fill seg.out_* and the report's status / iterations. Runs on pool threads
  // (one call per joint at a time; different joints concurrently). Must not allocate or throw.
  virtual void process_joint(const JointSegment& seg, JointReport* report) = 0;
  // Settle-mode compression the backend applied to joint `slot` in the last call (1 = none).
  virtual double settle_compression(int /*slot*/) const { return 1.0; }
  virtual bool settled(int /*slot*/) const { return true; }

  const CommonPostProcessOptions& common() const { return common_; }
  int num_joints() const { return static_cast<int>(channels_.size()); }

 private:
  void run_joint(int slot, const Trajectory& reference, int64_t first_row, int warm_shift);
  void fill_fallback(const JointSegment& seg, FallbackKind kind);

  CommonPostProcessOptions common_;
  TrajectoryLayout layout_;
  std::vector<int64_t> channels_;
  std::vector<KinematicLimits> limits_;
  std::unique_ptr<ThreadPool> pool_;

  // Per-joint column buffers [num_joints][H]: reference segment and outputs.
  std::vector<double> ref_cols_, q_cols_, v_cols_, a_cols_;
  Trajectory previous_;
  bool has_previous_ = false;
  // Start time of the last solve per segment length (full / stitched), for warm shifts.
  double last_start_full_ = 0, last_start_stitched_ = 0;
  bool has_full_ = false, has_stitched_ = false;
  PostProcessReport report_;
  int64_t num_calls_ = 0;
  int64_t total_fallbacks_ = 0;
};

}  // namespace fluxvla::postprocess
