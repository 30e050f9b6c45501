// Closed-loop rollouts of an artifact policy in a simulated environment (issue 15 "Rollout").
//
// ClosedLoopPolicy: the local runtime::Policy (runtime/policy.h) of an exported artifact for one
// control loop: the online adapter (the training windows and transforms, statistics from the
// artifact), the collator, the model, and the inverse transforms. predict(observation, request)
// returns the next H actions in robot space (denormalized, delta actions undone, padding cut):
// float32 [H, D], and the model-space chunk [H, D_m] the runtime keeps as RTC context; the RTC
// route of the request maps to the model's RtcMode (prefix and training_time -> kPrefix).
//
// run_episode(): reset(seed) -> settle_steps no-op actions -> the control loop in lock-step
// with the env, scheduled by the runtime's ActionChunkSchedule: by default {predict H, execute
// the first K} (synchronous, no delay); with RolloutOptions::inference_delay_steps d > 0 the
// prediction takes d control steps of simulated time (synchronous: the robot holds meanwhile;
// asynchronous: the previous chunk keeps executing and the first d rows of the new one are
// stale), with the RTC route of RolloutOptions::rtc; until success (checked after every step),
// the env ending the episode, the horizon, or a non-finite action, on any EvalEnv (the simulator
// or the environment bridge). The
// adapter's history is cleared at the episode start, and each chunk's sampling noise is seeded
// from the episode seed and the chunk number, so an episode is a function of (policy, task,
// seed, options) alone: bit-identical on one build whatever process or worker runs it.
// Not thread-safe: one ClosedLoopPolicy and Env per control loop.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "fluxvla/core/registry.h"
#include "fluxvla/core/sample.h"
#include "fluxvla/data/lerobot/info.h"
#include "fluxvla/data/pipeline/collator.h"
#include "fluxvla/data/pipeline/online_adapter.h"
#include "fluxvla/eval/embodiment.h"
#include "fluxvla/eval/episode_results.h"
#include "fluxvla/eval/eval_env.h"
#include "fluxvla/models/vla.h"
#include "fluxvla/runtime/policy.h"
#include "fluxvla/runtime/rtc.h"
#include "fluxvla/train/artifact.h"

namespace fluxvla::eval {

// Optional reordering between the environment's and the policy's state / action vectors.
struct EmbodimentMapping {
  std::optional<EmbodimentMap> state;   // env observation.state -> policy
  std::optional<EmbodimentMap> action;  // policy action -> env
};

// What acts in an episode: an artifact's policy (ClosedLoopPolicy) or a built-in task's scripted
// expert acting on a mirror of the env's physics (MirroredExpert, mirrored_expert.h).
// predict(): an empty PolicyOutput::actions means the source gave up (the episode fails).
class ActionSource : public runtime::Policy {
 public:
  // Dimension of a raw feature in its normalization statistics (0 when absent or none).
  virtual int64_t stats_dim(const std::string& key) const = 0;
};

class ClosedLoopPolicy final : public ActionSource {
 public:
  // `fps`: the control rate the observations arrive at (the environment's); `predict`: sampling
  // options (denoising steps; RTC modes are the runtime's, not used here).
  ClosedLoopPolicy(const Registry& registry, train::Policy policy, double fps,
                   models::PredictOptions predict = {});

  const runtime::PolicyInfo& info() const override { return info_; }
  void reset() override;  // a new episode: history cleared
  // `observation`: one time step (cameras, state, task, ...). InvalidArgument when the request's
  // RTC prefix does not have the model's [H, D_m] layout.
  runtime::PolicyOutput predict(const Sample& observation, const runtime::PolicyRequest& request) override;

  const train::Policy& policy() const { return policy_; }
  // [width, height] cameras should render at: the training dataset's frames (when its
  // meta/info.json is still readable), else the model's input size, else 224 x 224.
  std::pair<int, int> camera_size() const;
  int64_t stats_dim(const std::string& key) const override;

 private:
  train::Policy policy_;
  std::unique_ptr<data::OnlineAdapter> adapter_;
  std::shared_ptr<const data::Collator> collator_;
  models::PredictOptions predict_;
  runtime::PolicyInfo info_;
};

// The metadata of the dataset `policy` was trained on (its config's data.dataset.root), nullopt
// when that meta/info.json is no longer readable (moved or deleted since training).
std::optional<data::lerobot::DatasetInfo> training_dataset_info(const train::Policy& policy);

struct RolloutOptions {
  int64_t execute_steps = 0;          // K in [1, H]; 0: the whole chunk (H)
  int64_t inference_delay_steps = 0;  // d: simulated inference latency in control steps (>= 0)
  bool asynchronous = false;          // with d > 0: keep executing the previous chunk meanwhile
  runtime::RtcOptions rtc;            // the RTC context of each request
  int64_t settle_steps = 0;           // no-op steps after reset, before the policy acts
  std::vector<double> noop_action;    // the settle action (empty: zeros)
  int64_t horizon = 0;                // control steps before failure; 0: the task's
  std::string video_camera;  // camera of recorded rollouts ("": the task's first), at the env's image size
};

// One episode. `video_path` (relative to `out_dir`) non-empty: a frame of options.video_camera
// (default: the env's first video camera) after reset and after every step, written there as
// H.264 mp4.
EpisodeResult run_episode(EvalEnv& env, ActionSource& policy, const EmbodimentMapping& embodiment,
                          const EpisodeSpec& spec, const RolloutOptions& options,
                          const std::filesystem::path& out_dir, const std::string& video_path);

}  // namespace fluxvla::eval
