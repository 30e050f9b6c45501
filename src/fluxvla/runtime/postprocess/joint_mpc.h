// JointMpc: the joint-space MPC post-processor (registered as PostProcessor "JointMpc").
//
// Per continuous joint, one JointQp (joint_qp.h) over the segment: tracking weight, regularization,
// terminal-position and terminal-velocity (stop) weights, triple-integrator dynamics anchored at
// the initial state, box limits on v / a / j. Settle mode differs from tracking only by its
// default terminal / stop weights (1.0 each instead of 0), as in the original. Joints are solved
// in parallel when num_threads > 1. A joint whose solve does not converge, is infeasible or fails
// verification gets the configured fallback, reported per joint (see jointwise_post_processor.h).
//
// Allocation: the QPs (one per joint and segment length: H, and H - S + 1 with stitching) are
// built at construction when `period_s` is configured, otherwise on the first call; a call whose
// period differs from the one a QP was built for rebuilds it (allocates). With a fixed period,
// process() does not allocate after the first call.
#pragma once

#include <memory>
#include <optional>
#include <vector>

#include "fluxvla/core/registry.h"
#include "fluxvla/runtime/postprocess/joint_qp.h"
#include "fluxvla/runtime/postprocess/jointwise_post_processor.h"

namespace fluxvla::postprocess {

class JointMpc final : public JointwisePostProcessor {
 public:
  // The solver's own structs (MpcWeights, InteriorPointSettings) hold the one copy of the
  // defaults; these fields start from them.
  struct Options : CommonPostProcessOptions {
    double tracking_weight = MpcWeights{}.tracking;
    double regularization = MpcWeights{}.regularization;
    std::optional<double> terminal_weight;  // null: 1.0 in settle mode, 0.0 in tracking mode
    std::optional<double> stop_weight;      // null: 1.0 in settle mode, 0.0 in tracking mode
    std::optional<double> period_s;         // expected command period: build the QPs up front
    int64_t max_iterations = InteriorPointSettings{}.max_iterations;
    double tolerance = InteriorPointSettings{}.tolerance;
    bool warm_start = false;
    bool viable_terminal_state = MpcWeights{}.viable_terminal_state;

    template <class V>
    void visit(V& v) {
      visit_common(v);
      v.field("tracking_weight", &tracking_weight, "w_trk: weight of sum_t (q_t - q_ref_t)^2, > 0.");
      v.field(
          "regularization", &regularization,
          "lambda: weight of sum_t (v_t^2 + (dt a_t)^2 + (dt j_t)^2), > 0 (makes the QP strictly convex).");
      v.field("terminal_weight", &terminal_weight,
              "w_term on (q_{H-1} - q_ref_{H-1})^2, >= 0; null = 1.0 in settle mode, 0 in tracking mode.");
      v.field("stop_weight", &stop_weight,
              "w_stop on v_{H-1}^2, >= 0; null = 1.0 in settle mode, 0 in tracking mode.");
      v.field("period_s", &period_s,
              "Expected command period (s): builds the solvers at construction (null: on the first call).");
      v.field("max_iterations", &max_iterations, "Interior-point iterations per joint before falling back.");
      v.field(
          "tolerance", &tolerance,
          "Solver tolerance on normalised residuals (box residual / limit, complementarity, stationarity).");
      v.field(
          "viable_terminal_state", &viable_terminal_state,
          "Constrain the last state so it can be continued within the limits (|a_{H-1}| <= eps A, "
          "|v_{H-1}| <= V - dt eps A, eps = 0.01 min(1, dt J / A)); keeps stitched solves feasible; relaxed "
          "(and solved without) when out of reach. false = the original's problem exactly.");
      v.field(
          "warm_start", &warm_start,
          "Start each solve from the previous jerk sequence shifted by the chunk advance. Off by default: "
          "measured to cost the interior point more iterations than a cold start (docs/postprocessing.md).");
    }
    void validate() const;
    MpcWeights weights() const;
  };

  JointMpc(Options options, const BuildContext& ctx, TrajectoryLayout layout);

  const Options& options() const { return options_; }
  // Solver info of joint `slot`'s last solve.
  const QpInfo& last_info(int slot) const { return infos_[slot]; }

 private:
  void process_joint(const JointSegment& seg, JointReport* report) override;
  JointQp* solver_for(int slot, int length, double period_s);

  Options options_;
  std::vector<std::unique_ptr<JointQp>> full_;      // [num_joints], length H
  std::vector<std::unique_ptr<JointQp>> stitched_;  // [num_joints], length H - S + 1
  std::vector<QpInfo> infos_;
};

}  // namespace fluxvla::postprocess
