// ClosedLoopEvaluator: the evaluation flow every closed-loop evaluator shares (issue 15), with
// the environment left to the subclass: resolve the tasks (in the parent process) -> plan (task
// x trial, seed 1000000 + first_trial + trial) -> prepare the output folder (fresh, or --resume
// against plan.json) -> run the shards (sharded_evaluation.h; each worker loads the policy and
// asks the subclass for its envs) -> write the outputs (episode_results.h).
// SimEvaluator (sim_evaluator.cc): the built-in simulator. EnvBridgeEvaluator (env_bridge.h):
// an external benchmark behind the environment bridge.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "fluxvla/core/config_value.h"
#include "fluxvla/core/error.h"
#include "fluxvla/eval/closed_loop.h"
#include "fluxvla/eval/evaluator.h"
#include "fluxvla/eval/sharded_evaluation.h"

namespace fluxvla::eval {

// Options of every closed-loop evaluator (flat keys of its config block).
struct ClosedLoopOptions {
  int64_t trials = 10;
  int64_t first_trial = 0;
  int64_t execute_steps = 0;
  int64_t inference_delay_steps = 0;
  bool asynchronous = false;
  runtime::RtcOptions rtc;
  int64_t settle_steps = 0;
  std::vector<double> noop_action;
  int64_t horizon = 0;
  int64_t workers = 1;
  std::string shard_by = "episode";
  int64_t videos = 0;
  std::string video_camera;
  std::optional<std::vector<int64_t>> image_size;
  int64_t denoising_steps = 0;
  int64_t threads = 0;
  ConfigValue embodiment;
  std::string expert;

  template <class V>
  void visit(V& v) {
    v.field(
        "trials", &trials,
        "Episodes per task; trial i starts from seed 1000000 + first_trial + i (fixed evaluation states).");
    v.field("first_trial", &first_trial,
            "First evaluation state (configs/sim/eval_states/ pins the built-in ones).");
    v.field("execute_steps", &execute_steps,
            "K: actions executed from each predicted chunk of H (1 <= K <= H; 0: all H).");
    v.field(
        "inference_delay_steps", &inference_delay_steps,
        "d: simulated inference latency in control steps (>= 0; the env advances d steps per prediction).");
    v.field(
        "asynchronous", &asynchronous,
        "With d > 0: keep executing the previous chunk while predicting (its first d rows are then stale); "
        "false: hold while predicting. execute_steps is then the request interval.");
    v.field("rtc", &rtc,
            "Real-Time Chunking of each request (runtime.rtc; a route the policy refuses is an error).");
    v.field("settle_steps", &settle_steps,
            "No-op steps after reset before the policy acts (not counted in the horizon).");
    v.field("noop_action", &noop_action, "The settle action (empty: zeros).");
    v.field("horizon", &horizon, "Control steps before an episode fails (0: the task's horizon).");
    v.field("workers", &workers, "Worker processes (results are identical for any number).");
    v.field("shard_by", &shard_by, "How episodes go to workers: episode (index mod N) | task (task mod N).");
    v.field("videos", &videos,
            "Rollout videos recorded per task (the first N trials; mp4 in videos/<task>/).");
    v.field("video_camera", &video_camera, "Camera of the videos (\"\": the env's first camera).");
    v.field(
        "image_size", &image_size,
        "[width, height] the cameras render at (null: the training dataset's, else the model's input size).");
    v.field("denoising_steps", &denoising_steps,
            "Flow-matching Euler steps (0: the model's configured number).");
    v.field("threads", &threads, "Compute threads per worker (0: hardware threads / workers, at least 1).");
    v.field("embodiment", &embodiment,
            "null, or {env: LAYOUT, policy: LAYOUT}: reorder observation.state (env -> policy) and actions "
            "(policy -> env) by part name. LAYOUT: a convention (gr1, aloha, panda_eef; 'gr1:alphabetical' "
            "sorts its parts by name) or [{part: dim}, ...].");
    v.field("expert", &expert,
            "Instead of an artifact's policy: this built-in task's scripted expert (a task config file, or a "
            "name "
            "in configs/sim/tasks/) acting on a mirror of the env's physics; the env must report "
            "observation.privileged.qpos / qvel of the same MJCF (gym_aloha does). One action per step.");
  }
  void validate() const;
};

class ClosedLoopEvaluator : public Evaluator {
 public:
  nlohmann::ordered_json evaluate(const Registry& registry, const EvalContext& context) final;

 protected:
  struct TaskRef {
    std::string name;
    std::string suite;
    std::string source;  // config file or bridge env id (summary.json)
    double control_hz = 0;
  };
  ClosedLoopEvaluator(std::string name, ClosedLoopOptions common)
      : name_(std::move(name)), common_(std::move(common)) {}

  // In the parent, before any worker starts.
  virtual std::vector<TaskRef> resolve_tasks(const Registry& registry, const EvalContext& context) = 0;
  // In a worker: the env of task `task` rendering `cameras` (observation names) at `size`.
  virtual std::unique_ptr<EvalEnv> make_env(int64_t task, const std::vector<std::string>& cameras,
                                            std::pair<int, int> size, int64_t worker,
                                            const EvalContext& context) = 0;
  // Evaluator-specific settings that fix outcomes (plan.json, summary.json).
  virtual nlohmann::ordered_json describe() const = 0;

  const ClosedLoopOptions& common() const { return common_; }

 private:
  std::vector<EpisodeSpec> make_plan(const EvalContext& ctx) const;
  void check_rtc(const Registry& registry, const EvalContext& ctx) const;
  nlohmann::ordered_json plan_json(const EvalContext& ctx, const std::vector<EpisodeSpec>& plan) const;
  std::vector<EpisodeResult> prepare_output(const EvalContext& ctx,
                                            const std::vector<EpisodeSpec>& plan) const;
  EpisodeFn make_worker(const Registry& registry, const EvalContext& ctx, int64_t worker, int64_t workers);
  EmbodimentMapping build_embodiment() const;
  nlohmann::ordered_json header(const EvalContext& ctx) const;

  std::string name_;
  ClosedLoopOptions common_;
  std::vector<TaskRef> tasks_;
};

}  // namespace fluxvla::eval
