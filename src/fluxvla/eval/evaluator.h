// Evaluator: the registry category of policy evaluations (issue 7 "Evaluation after
// training"). An evaluator gets a policy rebuilt from an artifact (train/artifact.h) and writes
// its results under `out_dir` (summary.json at least), returning the summary.
//
// OfflineActionError ("OfflineActionError"): action error on held-out episodes. For each sample
// of its dataset (by default the artifact's training dataset config with `episodes` replaced),
// the artifact's transforms run in inference mode with the artifact's statistics, the model
// predicts the chunk, the pipeline's inverse maps it to robot space (denormalized, delta actions
// undone, padding cut), and the error against the recorded chunk is taken over the valid
// (not padded) steps: L1 and MSE per action dimension, in physical units. For scale, the
// summary also reports the same errors of a constant predictor (the statistics' mean action).
// Closed-loop simulation evaluators register here as they land.
#pragma once

#include <filesystem>
#include <string_view>

#include <nlohmann/json.hpp>

#include "fluxvla/core/registry.h"
#include "fluxvla/train/artifact.h"

namespace fluxvla::eval {

class Evaluator {
 public:
  static constexpr std::string_view kRegistryCategory = "Evaluator";
  virtual ~Evaluator() = default;
  virtual nlohmann::ordered_json evaluate(const Registry& registry, train::Policy& policy,
                                          const std::filesystem::path& out_dir) = 0;
};

void register_eval(Registry& registry);

}  // namespace fluxvla::eval
