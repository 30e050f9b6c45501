// Closed-loop evaluation records (issue 15 "Scheduling and results"): the episode plan, one
// result per episode as a JSON line, the aggregation into summary.json / tasks.json with Wilson
// 95% intervals, and report.html.
//
// Layout under the output folder:
//   plan.json        what was asked (evaluator options, artifact, episode list); --resume checks it
//   episodes.jsonl   one EpisodeResult per line, in plan order (written at the end, atomically)
//   workers/worker-<k>.jsonl  results as each worker finishes them (flushed per line: what an
//                    interrupted evaluation leaves behind, read back by --resume)
//   workers/worker-<k>.log    the worker's stderr
//   summary.json, tasks.json, report.html, videos/<task>/trial_<k>.mp4
// Thread-safety: plain values and functions.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace fluxvla::eval {

struct EpisodeSpec {
  int64_t index = 0;  // position in the plan
  int64_t task = 0;   // index into the evaluator's task list
  std::string task_name;
  std::string suite;
  int64_t trial = 0;
  uint64_t seed = 0;   // environment initial state and action-sampling noise
  bool video = false;  // record this episode's rollout
};

struct EpisodeResult {
  int64_t index = 0;
  std::string task;
  std::string suite;
  int64_t trial = 0;
  uint64_t seed = 0;
  int64_t steps = 0;  // control steps executed
  bool success = false;
  double reward = 0;  // final staged reward (1 = every goal predicate holds)
  double duration_s = 0;
  int64_t chunks = 0;  // policy calls
  // Control-loop quality (runtime schedule): ticks without a fresh command (held), rows dropped
  // as stale, and the action discontinuity: the mean L2 norm of a_k - a_(k-1) and of the third
  // difference a_k - 3 a_(k-1) + 3 a_(k-2) - a_(k-3) (jerk, per step^3), at chunk boundaries
  // (the first action of each new chunk) and inside chunks (0 when there were none).
  int64_t holds = 0;
  int64_t stale_rows = 0;
  double boundary_delta = 0, interior_delta = 0, boundary_jerk = 0, interior_jerk = 0;
  std::string failure;  // "" on success; "horizon" or the reason
  std::string instruction;
  std::string video;         // path relative to the output folder, "" when not recorded
  std::string state_digest;  // FNV-1a 64 of the final physics state (qpos, qvel): an audit of determinism
  int64_t worker = 0;

  nlohmann::ordered_json to_json() const;
  // Throws FormatError naming `where` and the missing / mistyped field.
  static EpisodeResult from_json(const nlohmann::json& j, const std::string& where);
  // Equal in everything a fixed seed determines (not duration_s or worker).
  bool same_outcome(const EpisodeResult& other) const;
};

// Wilson score interval for `successes` of `n` at z = 1.96; {0, 1} when n == 0.
std::pair<double, double> wilson_interval(int64_t successes, int64_t n, double z = 1.959963984540054);

// Reads a JSON-lines results file. A final line without its newline (a worker killed while
// writing) is skipped with a warning; any other bad line is a FormatError naming file and line.
std::vector<EpisodeResult> read_episode_results(const std::filesystem::path& path);

// A worker that did not finish: its exit status and the episodes it never reported.
struct WorkerFailure {
  int64_t worker = 0;
  std::string status;  // "exit status 1", "killed by signal 6"
  std::string error;   // the last lines of its log
  std::filesystem::path log;
  std::vector<EpisodeSpec> unfinished;
};

struct EvalReportInput {
  std::string evaluator;
  nlohmann::ordered_json header;  // artifact, checkpoint, options, ... (copied into summary.json)
  std::vector<EpisodeSpec> plan;
  std::vector<EpisodeResult> results;  // any order; sorted by index on output
  std::vector<WorkerFailure> failures;
  double seconds = 0;
  int64_t workers = 1;
};

// Writes episodes.jsonl, summary.json, tasks.json and report.html atomically; returns the summary.
// Success rates count finished episodes; summary.status is "complete" or "incomplete" (with the
// crashed workers and their unfinished episodes listed).
nlohmann::ordered_json write_eval_outputs(const std::filesystem::path& out_dir, const EvalReportInput& in);

// report.html alone (self-contained apart from the videos, referenced relatively).
std::string eval_report_html(const nlohmann::ordered_json& summary, const nlohmann::ordered_json& tasks,
                             const std::vector<EpisodeResult>& results);

}  // namespace fluxvla::eval
