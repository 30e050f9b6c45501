// Sharded episode scheduling for closed-loop evaluators (issue 15 "Scheduling and results").
//
// run_sharded() runs `pending` on `workers` processes. With one worker the episodes run in this
// process; with N > 1 each worker is a fork() of this process made before any policy is loaded
// (the per-worker setup `make_worker` runs in the child, so libtorch is initialized after the
// fork, never inherited). Episodes go to workers by plan index (kEpisode: index mod N) or by
// task (kTask: task mod N). Every result is appended to workers/worker-<k>.jsonl and flushed as
// soon as the episode ends (an interrupted run keeps what it finished; --resume reads it back),
// a child's stderr goes to workers/worker-<k>.log, and a worker that exits non-zero or dies by a
// signal is returned as a WorkerFailure with the episodes it never reported: never dropped.
// A progress line (episodes done, live success rate with its interval, ETA) goes to stderr.
//
// Fault injection for tests: FLUXVLA_EVAL_FAULT=abort:<plan index> makes the worker that is
// about to run that episode abort().
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "fluxvla/eval/episode_results.h"

namespace fluxvla::eval {

enum class ShardBy { kEpisode, kTask };

struct ShardOptions {
  int64_t workers = 1;
  ShardBy by = ShardBy::kEpisode;
  bool progress = true;
  int64_t finished_before = 0;  // resumed episodes (for the progress line)
  int64_t successes_before = 0;
  int64_t total = 0;  // planned episodes (for the progress line)
};

// Runs one episode; built once per worker by make_worker(worker index).
using EpisodeFn = std::function<EpisodeResult(const EpisodeSpec&)>;

struct ShardOutcome {
  std::vector<EpisodeResult> results;  // every episode that finished, any order
  std::vector<WorkerFailure> failures;
};

ShardOutcome run_sharded(const std::vector<EpisodeSpec>& pending, const ShardOptions& options,
                         const std::filesystem::path& out_dir,
                         const std::function<EpisodeFn(int64_t worker)>& make_worker);

}  // namespace fluxvla::eval
