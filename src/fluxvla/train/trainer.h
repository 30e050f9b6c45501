// The training runner (issue 7; DESIGN.md section 7). One experiment config drives it:
//
//   run:   {name, root}                 -> the run directory root/name
//   data:  ...                          -> data/pipeline/data_config.h
//   model: {type: <VLA>, ...}           -> models/vla.h
//   train: {seed, max_steps, optimizer, scheduler, checkpoint, ...}   (TrainOptions below)
//   eval:  {type: <Evaluator>, ...}     -> run by eval-after-train in a fresh process
//
// Lifecycle of run_training(): setup (run dir; config.yaml and config.resolved.yaml first;
// data pipeline and stats.json; model built for the data's dimensions, model_env.json;
// optimizer, schedule; resume state) -> train (max_steps optimizer steps of
// grad_accumulation_steps micro-batches, gradient clipping, non-finite detection naming the
// step and parameter, metrics averaged over ranks every log_every_steps into metrics.jsonl and
// TensorBoard, checkpoints every checkpoint.every_steps) -> final checkpoint -> artifact export
// (rank 0) -> release (process group, loader threads). Eval-after-train is the caller's step
// (apps: a fresh `fluxvla eval` process), since it must not share this process's state.
//
// Determinism: model init from train.seed; data order and augmentation from data.loader.seed;
// per-step randomness (e.g. flow-matching noise) from torch::manual_seed(hash(seed, step,
// rank)) at the start of every step, so no RNG state needs saving and a resumed run repeats the
// same draws. Threads: train.threads.intra_op (recorded in the resolved config). Resume
// (`resume_dir`): the latest complete checkpoint's weights, optimizer state, step and data
// position — the continuation is bit-identical to an uninterrupted run on CPU with fixed threads.
// Distributed: DistributedEnv::from_environment() (torchrun-style); data sharded by rank;
// parameters broadcast from rank 0; gradients averaged in buckets.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "fluxvla/core/config_value.h"
#include "fluxvla/core/options.h"
#include "fluxvla/core/registry.h"

namespace fluxvla::train {

struct CheckpointOptions {
  int64_t every_steps = 500;
  int64_t keep_last = 2;
  template <class V>
  void visit(V& v) {
    v.field("every_steps", &every_steps, "Checkpoint period in optimizer steps (0: only the final one).");
    v.field("keep_last", &keep_last, "Complete checkpoints kept (older ones are deleted).");
  }
  void validate() const;
};

struct ThreadOptions {
  int64_t intra_op = 1;
  template <class V>
  void visit(V& v) {
    v.field("intra_op", &intra_op,
            "torch intra-op threads (1 measured fastest on 2 cores with loader threads).");
  }
};

struct TrainOptions {
  std::string type = "Trainer";
  uint64_t seed = 42;
  int64_t max_steps = 1000;
  int64_t grad_accumulation_steps = 1;
  double grad_clip_norm = 1.0;
  int64_t log_every_steps = 10;
  bool tensorboard = true;
  bool eval_after_train = false;
  CheckpointOptions checkpoint;
  ThreadOptions threads;
  ConfigValue optimizer;  // Component<Optimizer> (resolved by the trainer)
  ConfigValue scheduler;  // Component<Scheduler>
  template <class V>
  void visit(V& v) {
    v.field("type", &type, "Runner type: Trainer (single or multi-process: --nproc / WORLD_SIZE).");
    v.field("seed", &seed, "Seed of model initialization and per-step randomness.");
    v.field("max_steps", &max_steps, "Optimizer steps.");
    v.field("grad_accumulation_steps", &grad_accumulation_steps, "Micro-batches per optimizer step.");
    v.field("grad_clip_norm", &grad_clip_norm, "Clip the global gradient norm to this (0: off).");
    v.field("log_every_steps", &log_every_steps, "Metrics period (averaged over ranks).");
    v.field("tensorboard", &tensorboard, "Also write TensorBoard event files next to metrics.jsonl.");
    v.field("eval_after_train", &eval_after_train,
            "Run the `eval` evaluator on the exported artifact afterwards.");
    v.field("checkpoint", &checkpoint, "Checkpoint period and retention.");
    v.field("threads", &threads, "Thread policy.");
    v.field("optimizer", &optimizer, "{type: AdamW | SGD, ...}.");
    v.field("scheduler", &scheduler, "{type: Constant | WarmupCosine | Linear | Step, ...}.");
  }
  void validate() const;
};

struct TrainRequest {
  std::string config_path;
  std::vector<std::string> overrides;
  std::optional<std::filesystem::path> resume_dir;  // continue this run
  std::optional<std::filesystem::path> run_dir;     // instead of run.root / run.name
  bool progress = true;                             // a progress line on a terminal
};

struct TrainResult {
  std::filesystem::path run_dir;
  std::filesystem::path artifact_dir;  // empty on ranks > 0
  int64_t steps = 0;
  double last_loss = 0;
  bool eval_after_train = false;
};

TrainResult run_training(const Registry& registry, const TrainRequest& request);

// Registers the train layer's categories (Optimizer, Scheduler).
void register_train(Registry& registry);

}  // namespace fluxvla::train
