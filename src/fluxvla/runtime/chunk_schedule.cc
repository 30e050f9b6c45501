#include "fluxvla/runtime/chunk_schedule.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::runtime {

namespace {
constexpr size_t kDelayWindow = 8;
}

void ScheduleOptions::validate() const {
  if (horizon < 1)
    throw InvalidArgument(fmt::format("chunk schedule: horizon must be >= 1, got {}", horizon));
  if (action_dim < 1)
    throw InvalidArgument(fmt::format("chunk schedule: action_dim must be >= 1, got {}", action_dim));
  if (!(period_s > 0) || !std::isfinite(period_s))
    throw InvalidArgument(fmt::format("chunk schedule: period must be > 0 s, got {}", period_s));
  if (execute_steps < 1 || execute_steps > horizon)
    throw InvalidArgument(
        fmt::format("chunk schedule: execute_steps {} must be in [1, H = {}]", execute_steps, horizon));
  rtc.validate();
}

ActionChunkSchedule::ActionChunkSchedule(ScheduleOptions options) : o_(std::move(options)) {
  o_.validate();
  commands_.assign(static_cast<size_t>(o_.horizon * o_.action_dim), 0.0);
}

int64_t ActionChunkSchedule::row_at(double t) const {
  return static_cast<int64_t>(std::floor((t - t_obs_) / o_.period_s + 0.5));
}

bool ActionChunkSchedule::wants_request(double t) const {
  if (!has_chunk_) return true;  // the caller keeps at most one request in flight
  if (o_.asynchronous) {
    return t - last_request_tick_ >= (static_cast<double>(o_.execute_steps) - 0.5) * o_.period_s;
  }
  return executed_in_chunk_ >= o_.execute_steps || row_at(t) >= o_.horizon;
}

void ActionChunkSchedule::on_request(double t, double t_obs) {
  (void)t_obs;
  requested_ = true;
  last_request_tick_ = t;
}

int64_t ActionChunkSchedule::committed_rows() const {
  if (o_.rtc.route == RtcRoute::kNone) return 0;
  if (o_.rtc.prefix_steps > 0) return o_.rtc.prefix_steps;
  double worst = 0;
  for (double d : delays_) worst = std::max(worst, d);
  return delay_steps(worst, o_.period_s);
}

RtcInputs ActionChunkSchedule::rtc_inputs(double t_obs) const {
  RtcInputs in;
  if (o_.rtc.route == RtcRoute::kNone || !has_chunk_ || model_actions_.numel() == 0) return in;
  const AlignedPrefix a = align_previous_chunk(model_actions_, t_obs_, t_obs, o_.period_s, o_.horizon);
  in.route = o_.rtc.route;
  in.prefix = a.prefix;
  in.prefix_length = std::min(committed_rows(), a.remaining);
  in.schedule = o_.rtc.schedule;
  in.max_guidance_weight = o_.rtc.max_guidance_weight;
  return in;
}

int64_t ActionChunkSchedule::install(std::span<const double> commands, Array model_actions, double t_obs,
                                     double t_ready) {
  if (static_cast<int64_t>(commands.size()) != o_.horizon * o_.action_dim)
    throw InvalidArgument(fmt::format("chunk schedule: a chunk of {} values, expected H * D = {} * {}",
                                      commands.size(), o_.horizon, o_.action_dim));
  if (model_actions.numel() != 0 && (model_actions.ndim() != 2 || model_actions.dim(0) != o_.horizon))
    throw InvalidArgument(fmt::format("chunk schedule: model actions {} are not [H = {}, D_m]",
                                      model_actions.describe(), o_.horizon));
  if (!(t_ready >= t_obs - 1e-9))
    throw InvalidArgument(fmt::format(
        "chunk schedule: chunk ready at {:.6f} s before its observation at {:.6f} s", t_ready, t_obs));
  if (has_chunk_) {
    // Rows of the old chunk planned from now on that will never run.
    const int64_t from = std::max(next_unexecuted_, std::max<int64_t>(row_at(t_ready), first_fresh_));
    stats_.unused_rows += std::max<int64_t>(0, o_.horizon - from);
  }
  std::copy(commands.begin(), commands.end(), commands_.begin());
  model_actions_ = model_actions.numel() != 0 ? model_actions.to(DType::kFloat32).copy() : Array();
  t_obs_ = t_obs;
  t_ready_ = t_ready;
  has_chunk_ = true;
  ++chunk_;
  ++stats_.chunks;
  executed_in_chunk_ = 0;
  // Stale: the row's tick (within half a period of its planned time) passed before arrival.
  int64_t stale = 0;
  while (stale < o_.horizon && t_obs + (static_cast<double>(stale) + 0.5) * o_.period_s < t_ready - 1e-9)
    ++stale;
  first_fresh_ = stale;
  next_unexecuted_ = stale;
  stats_.stale_rows += stale;
  delays_.push_back(t_ready - t_obs);
  if (delays_.size() > kDelayWindow) delays_.pop_front();
  return stale;
}

bool ActionChunkSchedule::command_at(double t, std::span<double> out, CommandRecord* record) {
  if (!has_chunk_) return false;
  const int64_t row = row_at(t);
  if (row < first_fresh_ || row >= o_.horizon || t < t_ready_ - 1e-9) {
    ++stats_.underruns;
    return false;
  }
  if (static_cast<int64_t>(out.size()) != o_.action_dim)
    throw InvalidArgument(
        fmt::format("chunk schedule: command buffer of {} values, expected {}", out.size(), o_.action_dim));
  std::copy_n(commands_.begin() + row * o_.action_dim, o_.action_dim, out.begin());
  ++stats_.executed;
  ++executed_in_chunk_;
  next_unexecuted_ = row + 1;
  if (record != nullptr) {
    record->tick_s = t;
    record->planned_s = t_obs_ + static_cast<double>(row) * o_.period_s;
    record->ready_s = t_ready_;
    record->chunk = chunk_;
    record->row = row;
  }
  return true;
}

void ActionChunkSchedule::reset() {
  has_chunk_ = false;
  model_actions_ = Array();
  requested_ = false;
  last_request_tick_ = 0;
  executed_in_chunk_ = 0;
  first_fresh_ = 0;
  next_unexecuted_ = 0;
  delays_.clear();
}

}  // namespace fluxvla::runtime
