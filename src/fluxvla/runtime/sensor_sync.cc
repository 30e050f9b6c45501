#include "fluxvla/runtime/sensor_sync.h"

#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::runtime {

SensorBuffer::SensorBuffer(std::string key, double nominal_hz, size_t capacity)
    : key_(std::move(key)), nominal_hz_(nominal_hz), capacity_(capacity) {
  if (capacity_ < 1) throw InvalidArgument(fmt::format("sensor buffer '{}': capacity must be >= 1", key_));
}

void SensorBuffer::push(SensorFrame frame) {
  if (!(frame.available_s >= frame.stamp_s))
    throw InvalidArgument(fmt::format("sensor '{}': frame available at {:.6f} s before its stamp {:.6f} s",
                                      key_, frame.available_s, frame.stamp_s));
  std::lock_guard lock(mutex_);
  recent_stamps_.push_back(frame.stamp_s);
  while (recent_stamps_.size() > 1 && recent_stamps_.back() - recent_stamps_.front() > 2.0)
    recent_stamps_.pop_front();
  frames_.push_back(std::move(frame));
  while (frames_.size() > capacity_) frames_.pop_front();
}

bool SensorBuffer::closest_visible(double now, double stamp, SensorFrame* out) const {
  std::lock_guard lock(mutex_);
  double best = std::numeric_limits<double>::infinity();
  const SensorFrame* pick = nullptr;
  for (const SensorFrame& f : frames_) {
    if (f.available_s > now) continue;
    const double d = std::abs(f.stamp_s - stamp);
    if (d < best) best = d, pick = &f;
  }
  if (pick == nullptr) return false;
  *out = *pick;
  return true;
}

bool SensorBuffer::newest_visible(double now, SensorFrame* out, double max_stamp) const {
  std::lock_guard lock(mutex_);
  for (auto it = frames_.rbegin(); it != frames_.rend(); ++it) {
    if (it->available_s <= now && it->stamp_s <= max_stamp) {
      *out = *it;
      return true;
    }
  }
  return false;
}

int64_t SensorBuffer::visible_count_since(double now, double window_s) const {
  std::lock_guard lock(mutex_);
  // A stream younger than the window has no rate yet.
  if (recent_stamps_.empty() || recent_stamps_.front() > now - window_s) return -1;
  int64_t n = 0;
  for (double s : recent_stamps_) n += (s > now - window_s && s <= now) ? 1 : 0;
  return n;
}

void SensorBuffer::clear() {
  std::lock_guard lock(mutex_);
  frames_.clear();
  recent_stamps_.clear();
}

const char* to_string(SyncProblem problem) {
  switch (problem) {
    case SyncProblem::kNone: return "ok";
    case SyncProblem::kMissing: return "missing";
    case SyncProblem::kStale: return "stale";
    case SyncProblem::kMisaligned: return "misaligned";
  }
  return "?";
}

SensorSynchronizer::SensorSynchronizer(std::vector<std::shared_ptr<SensorBuffer>> streams,
                                       SyncOptions options)
    : streams_(std::move(streams)), o_(options) {
  if (streams_.empty()) throw InvalidArgument("sensor synchronizer: no streams");
  if (!(o_.tolerance_s >= 0) || !(o_.max_age_s > 0))
    throw InvalidArgument(fmt::format("sensor synchronizer: tolerance_s {} must be >= 0 and max_age_s {} > 0",
                                      o_.tolerance_s, o_.max_age_s));
}

SyncResult SensorSynchronizer::sync(double now, Sample* out) const {
  SyncResult r;
  SensorFrame ref;
  const SensorBuffer& reference = *streams_.front();
  if (!reference.newest_visible(now, &ref)) {
    r.problem = SyncProblem::kMissing;
    r.stream = reference.key();
    r.detail = fmt::format("{}: no frame", reference.key());
    return r;
  }
  // The newest time every other stream has reached.
  double bound = std::numeric_limits<double>::infinity();
  for (size_t i = 1; i < streams_.size(); ++i) {
    SensorFrame f;
    if (!streams_[i]->newest_visible(now, &f)) {
      r.problem = SyncProblem::kMissing;
      r.stream = streams_[i]->key();
      r.detail = fmt::format("{}: no frame", r.stream);
      return r;
    }
    bound = std::min(bound, f.stamp_s);
  }
  // None old enough: keep the newest (the misalignment is reported below).
  if (std::isfinite(bound)) reference.newest_visible(now, &ref, bound + o_.tolerance_s);
  r.t_obs = ref.stamp_s;
  if (now - ref.stamp_s > o_.max_age_s) {
    r.problem = SyncProblem::kStale;
    r.stream = reference.key();
    r.detail = fmt::format("{}: newest frame is {:.1f} ms old (max {:.1f} ms)", reference.key(),
                           (now - ref.stamp_s) * 1e3, o_.max_age_s * 1e3);
    return r;
  }
  std::vector<SensorFrame> frames{ref};
  for (size_t i = 1; i < streams_.size(); ++i) {
    const SensorBuffer& s = *streams_[i];
    SensorFrame f;
    if (!s.closest_visible(now, ref.stamp_s, &f)) {
      r.problem = SyncProblem::kMissing;
      r.stream = s.key();
      r.detail = fmt::format("{}: no frame", s.key());
      return r;
    }
    const double skew = std::abs(f.stamp_s - ref.stamp_s);
    if (skew > o_.tolerance_s) {
      const bool old = now - f.stamp_s > o_.max_age_s;
      r.problem = old ? SyncProblem::kStale : SyncProblem::kMisaligned;
      r.stream = s.key();
      r.detail = fmt::format("{}: closest frame is {:.1f} ms from the state (tolerance {:.1f} ms){}", s.key(),
                             skew * 1e3, o_.tolerance_s * 1e3,
                             old ? fmt::format(", {:.1f} ms old", (now - f.stamp_s) * 1e3) : "");
      return r;
    }
    frames.push_back(std::move(f));
  }
  for (size_t i = 0; i < streams_.size(); ++i) {
    const SensorBuffer& s = *streams_[i];
    if (s.nominal_hz() > 0) {
      const int64_t count = s.visible_count_since(now, 1.0);
      if (count >= 0 && static_cast<double>(count) < o_.min_rate_fraction * s.nominal_hz())
        r.slow_streams.push_back(s.key());
    }
  }
  for (size_t i = 0; i < streams_.size(); ++i) out->set(streams_[i]->key(), frames[i].data);
  return r;
}

}  // namespace fluxvla::runtime
