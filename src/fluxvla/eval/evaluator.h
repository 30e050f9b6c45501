// Evaluator: the registry category of policy evaluations (issue 7 "Evaluation after
// training", issue 15 closed loop). An evaluator gets an EvalContext (the artifact, a loader
// that rebuilds the policy from it strictly, the output folder and the run-time switches of
// `fluxvla eval`), writes its results under ctx.out_dir (summary.json at least) and returns the
// summary. Closed-loop evaluators load the policy in each worker process (after fork), which is
// why the context carries a loader rather than a loaded policy.
//
// OfflineActionError ("OfflineActionError"): action error on held-out episodes. For each sample
// of its dataset (by default the artifact's training dataset config with `episodes` replaced),
// the artifact's transforms run in inference mode with the artifact's statistics, the model
// predicts the chunk, the pipeline's inverse maps it to robot space (denormalized, delta actions
// undone, padding cut), and the error against the recorded chunk is taken over the valid
// (not padded) steps: L1 and MSE per action dimension, in physical units. For scale, the
// summary also reports the same errors of a constant predictor (the statistics' mean action).
// SimEvaluator ("SimEvaluator", sim_evaluator.cc): closed-loop rollouts in the built-in suites;
// see closed_loop.h (episode semantics), sharded_evaluation.h (workers, crash reporting) and
// episode_results.h (outputs).
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string_view>

#include <nlohmann/json.hpp>

#include "fluxvla/core/registry.h"
#include "fluxvla/train/artifact.h"

namespace fluxvla::eval {

struct EvalContext {
  std::filesystem::path artifact;
  std::function<train::Policy()> load_policy;  // load_policy(registry, artifact) unless a test swaps it
  std::filesystem::path out_dir;
  std::filesystem::path config_dir;  // folder of --config (relative task paths), "" for none
  std::optional<int64_t> workers;    // --workers (null: the evaluator config's)
  std::optional<int64_t> videos;     // --video N per task (null: the config's)
  bool resume = false;               // --resume: continue from the episodes already recorded
  bool progress = true;
};

class Evaluator {
 public:
  static constexpr std::string_view kRegistryCategory = "Evaluator";
  virtual ~Evaluator() = default;
  virtual nlohmann::ordered_json evaluate(const Registry& registry, const EvalContext& context) = 0;
};

// A context whose loader calls train::load_policy(registry, artifact).
EvalContext make_eval_context(const Registry& registry, const std::filesystem::path& artifact,
                              const std::filesystem::path& out_dir);

void register_eval(Registry& registry);

}  // namespace fluxvla::eval
