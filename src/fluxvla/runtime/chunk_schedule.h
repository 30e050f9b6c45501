// ActionChunkSchedule: which action the robot executes at each control tick, which chunk it
// comes from, and when the next chunk is asked for (DESIGN.md section 8). Clock-free: the
// caller passes times in seconds on one monotonic clock (wall clock in the real-time runner,
// simulated time in lock-step rollouts), so the same logic drives both.
//
// Timing model. A chunk answers an observation stamped t_obs: row i is planned for
// t_obs + i * dt. It becomes available at t_ready (after prediction and post-processing);
// rows whose tick has already passed then (t_obs + i * dt + dt / 2 < t_ready) are stale and are
// dropped before execution. At tick t the command is row round((t - t_obs) / dt) of the newest
// chunk, if that row exists and is fresh; otherwise there is nothing to execute (an underrun:
// the caller holds). Synchronous execution installs a chunk with t_obs = t_ready = the tick it
// starts at (the robot waited for it), so nothing is stale.
// Requests. Synchronous: a new chunk is wanted once `execute_steps` rows of the current one
// have been executed (or it ran out). Asynchronous: every `execute_steps` ticks after the
// previous request (or at once when there is no chunk); the caller keeps at most one request
// in flight. RTC: rtc_inputs() aligns the current chunk (model space) to the new query time and
// commits d rows (RtcOptions::prefix_steps, or the measured delay: the largest of the last
// 8 chunks' t_ready - t_obs, in periods).
// Not thread-safe: the runner serializes calls (its control thread).
#pragma once

#include <cstdint>
#include <deque>
#include <span>
#include <vector>

#include "fluxvla/core/sample.h"
#include "fluxvla/runtime/policy.h"
#include "fluxvla/runtime/rtc.h"

namespace fluxvla::runtime {

struct ScheduleOptions {
  int64_t horizon = 0;        // H rows per chunk
  int64_t action_dim = 0;     // D
  double period_s = 0;        // dt
  int64_t execute_steps = 0;  // s in [1, H]
  bool asynchronous = false;
  RtcOptions rtc;
  void validate() const;  // InvalidArgument naming the field
};

struct ScheduleStats {
  int64_t chunks = 0;
  int64_t executed = 0;     // commands returned by command_at
  int64_t stale_rows = 0;   // rows dropped because their tick had passed on arrival
  int64_t underruns = 0;    // ticks with nothing fresh to execute after the first chunk
  int64_t unused_rows = 0;  // fresh rows superseded by a newer chunk before their tick
};

// One executed command, for logs, plots and boundary metrics.
struct CommandRecord {
  double tick_s = 0;     // when it was executed
  double planned_s = 0;  // the time its row was planned for
  double ready_s = 0;    // when its chunk became available
  int64_t chunk = -1;    // chunk number (0-based)
  int64_t row = -1;
};

class ActionChunkSchedule {
 public:
  explicit ActionChunkSchedule(ScheduleOptions options);

  const ScheduleOptions& options() const { return o_; }
  bool has_chunk() const { return has_chunk_; }

  // Whether a request should be sent at tick `t` (the caller has none in flight).
  bool wants_request(double t) const;
  // Records that a request for an observation stamped `t_obs` was sent at tick `t`.
  void on_request(double t, double t_obs);
  // The RTC inputs of a request for an observation stamped `t_obs` (route none: empty).
  RtcInputs rtc_inputs(double t_obs) const;

  // Installs a chunk: `commands` [H * D] robot space (post-processed), `model_actions` float32
  // [H, D_m] (may be empty when RTC is off). InvalidArgument on a wrong size or t_ready < t_obs.
  // Returns the number of stale rows.
  int64_t install(std::span<const double> commands, Array model_actions, double t_obs, double t_ready);

  // The command for tick `t` into `out` (D values); false when there is none (hold).
  bool command_at(double t, std::span<double> out, CommandRecord* record = nullptr);

  // The committed rows d the next request would use (0 with route none).
  int64_t committed_rows() const;
  // Delay of the newest chunk, t_ready - t_obs (0 before the first).
  double last_delay_s() const { return delays_.empty() ? 0.0 : delays_.back(); }

  const ScheduleStats& stats() const { return stats_; }
  // Forgets the chunk, the delays and the request timing (a new episode); keeps the stats.
  void reset();

 private:
  int64_t row_at(double t) const;

  ScheduleOptions o_;
  bool has_chunk_ = false;
  std::vector<double> commands_;
  Array model_actions_;
  double t_obs_ = 0, t_ready_ = 0;
  int64_t chunk_ = -1;
  int64_t first_fresh_ = 0;
  int64_t executed_in_chunk_ = 0;
  int64_t next_unexecuted_ = 0;  // first row not yet executed nor skipped
  bool requested_ = false;
  double last_request_tick_ = 0;
  std::deque<double> delays_;
  ScheduleStats stats_;
};

}  // namespace fluxvla::runtime
