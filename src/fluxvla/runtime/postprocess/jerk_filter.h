// JerkLimitedFilter: the jerk-limited online filter post-processor (registered as
// PostProcessor "JerkLimitedFilter"), a second realization of the post-processing contract.
//
// Per continuous joint, an online trajectory generator (jerk_profile.h) advances a feasible
// state one period at a time towards the next reference waypoint, planned as a time-optimal
// motion to that waypoint at rest (zero target velocity and acceleration, like the original's
// Ruckig stepping). Limits hold by construction from an admissible initial state.
//   tracking: H rows following the reference stream (with the lag of a rest-to-rest planner).
//   settle:   runs settle_steps periods past the last waypoint so the joint can come to rest,
//             then resamples the H - 1 + settle_steps periods onto the H rows (time compression
//             c = (H - 1 + settle_steps) / (H - 1)). Resampling multiplies velocity by c,
//             acceleration by c^2, jerk by c^3, so the extended run uses limits V/c, A/c^2, J/c^3
//             and initial state (q0, v0/c, a0/c^2): the resampled rows then start exactly at the
//             initial state and respect V, A, J. The output is verified again after resampling
//             (the common verification); a violation falls back and is reported.
//             The resampling reuses the run's own plans (row i needs the plan of step
//             floor(i c) + 1), so settle mode costs H - 1 + settle_steps plans per joint.
// Real-time: no buffers beyond the common ones; process() does not allocate.
#pragma once

#include <vector>

#include "fluxvla/core/registry.h"
#include "fluxvla/runtime/postprocess/jointwise_post_processor.h"

namespace fluxvla::postprocess {

class JerkLimitedFilter final : public JointwisePostProcessor {
 public:
  struct Options : CommonPostProcessOptions {
    int64_t settle_steps = 15;

    template <class V>
    void visit(V& v) {
      visit_common(v);
      v.field("settle_steps", &settle_steps,
              "Settle mode: periods the generator may run past the last waypoint before the result is "
              "resampled to the horizon (>= 0).");
    }
    void validate() const;
  };

  JerkLimitedFilter(Options options, const BuildContext& ctx, TrajectoryLayout layout);

  const Options& options() const { return options_; }

 private:
  void process_joint(const JointSegment& seg, JointReport* report) override;
  double settle_compression(int slot) const override { return compression_[slot]; }
  bool settled(int slot) const override { return settled_[slot] != 0; }

  Options options_;
  std::vector<double> compression_;
  std::vector<char> settled_;
};

}  // namespace fluxvla::postprocess
