#include "fluxvla/runtime/operator.h"

#include <algorithm>
#include <chrono>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::runtime {

CommandChannel::CommandChannel(int64_t dim, double min_interval_s)
    : dim_(dim), min_interval_s_(min_interval_s), pending_(static_cast<size_t>(dim), 0.0) {
  if (dim < 1) throw InvalidArgument(fmt::format("command channel: dimension must be >= 1, got {}", dim));
  if (!(min_interval_s >= 0))
    throw InvalidArgument(
        fmt::format("command channel: min_interval_s must be >= 0, got {}", min_interval_s));
}

bool CommandChannel::publish(std::span<const double> command, double t, bool hold) {
  if (static_cast<int64_t>(command.size()) != dim_)
    throw InvalidArgument(
        fmt::format("command channel: a command of {} values, expected {}", command.size(), dim_));
  std::lock_guard lock(mutex_);
  if (last_t_ && t - *last_t_ < min_interval_s_ - 1e-9) {
    ++refused_;
    return false;
  }
  last_t_ = t;
  std::copy(command.begin(), command.end(), pending_.begin());
  has_pending_ = true;
  pending_hold_ = hold;
  ++sequence_;
  ++published_;
  return true;
}

bool CommandChannel::publish_and_wait(std::span<const double> command, double t, double timeout_s) {
  if (!publish(command, t)) return false;
  std::unique_lock lock(mutex_);
  const uint64_t mine = sequence_;
  return taken_cv_.wait_for(lock, std::chrono::duration<double>(timeout_s),
                            [&] { return taken_sequence_ >= mine; });
}

void CommandChannel::cancel() {
  std::lock_guard lock(mutex_);
  has_pending_ = false;
}

bool CommandChannel::take(std::vector<double>* out, bool* hold) {
  {
    std::lock_guard lock(mutex_);
    if (!has_pending_) return false;
    out->assign(pending_.begin(), pending_.end());
    if (hold != nullptr) *hold = pending_hold_;
    has_pending_ = false;
    taken_sequence_ = sequence_;
  }
  taken_cv_.notify_all();
  return true;
}

int64_t CommandChannel::refused() const {
  std::lock_guard lock(mutex_);
  return refused_;
}

int64_t CommandChannel::published() const {
  std::lock_guard lock(mutex_);
  return published_;
}

}  // namespace fluxvla::runtime
