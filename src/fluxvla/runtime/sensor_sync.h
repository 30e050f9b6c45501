// Sensor streams into bounded buffers, and their synchronization into one observation
// (DESIGN.md section 8: operators report missing, stale or misaligned inputs, never pass them on).
//
// SensorBuffer: the newest `capacity` frames of one stream, each with its source timestamp
// (when the sensor captured it) and the time it became available to the consumer (capture
// + transport latency); a frame is invisible before its available time. Thread-safe: one
// producer thread pushes while the runner reads.
// SensorSynchronizer::sync(now): the observation time t_obs is the stamp of the newest reference
// frame (the state) that every stream can match: at or before the oldest of the other streams'
// newest visible stamps (+ tolerance), so a slow camera delays the observation instead of being
// paired with a newer state; every other stream contributes its visible frame closest to t_obs.
// Problems, each naming the stream: missing (no visible frame), stale (now - t_obs above
// max_age_s), misaligned (|stamp - t_obs| above tolerance_s). Rate monitors: each stream's
// frame rate over the last second is compared with its nominal rate; below min_rate_fraction
// of it the stream is listed in `slow_streams` (a warning: the observation still passes).
// Not thread-safe itself (the runner's control thread calls it); the buffers are.
#pragma once

#include <cstdint>
#include <deque>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "fluxvla/core/sample.h"

namespace fluxvla::runtime {

struct SensorFrame {
  double stamp_s = 0;      // source timestamp (capture time), runner clock
  double available_s = 0;  // when the consumer may see it (>= stamp_s)
  Array data;
};

class SensorBuffer {
 public:
  SensorBuffer(std::string key, double nominal_hz, size_t capacity = 8);
  const std::string& key() const { return key_; }
  double nominal_hz() const { return nominal_hz_; }

  void push(SensorFrame frame);
  // The visible frame (available_s <= now) closest to `stamp`; false when none is visible.
  bool closest_visible(double now, double stamp, SensorFrame* out) const;
  // The newest visible frame stamped at or before `max_stamp`.
  bool newest_visible(double now, SensorFrame* out,
                      double max_stamp = std::numeric_limits<double>::infinity()) const;
  // Frames stamped within (now - window_s, now]; -1 while the stream is younger than the window.
  int64_t visible_count_since(double now, double window_s) const;
  void clear();

 private:
  std::string key_;
  double nominal_hz_;
  size_t capacity_;
  mutable std::mutex mutex_;
  std::deque<SensorFrame> frames_;    // by push order (stamps ascending)
  std::deque<double> recent_stamps_;  // for the rate monitor (last ~2 s)
};

struct SyncOptions {
  double tolerance_s = 0.025;  // max |stamp - t_obs| of a non-reference stream
  double max_age_s = 0.2;      // max now - t_obs
  double min_rate_fraction = 0.5;
};

enum class SyncProblem { kNone, kMissing, kStale, kMisaligned };
const char* to_string(SyncProblem problem);

struct SyncResult {
  SyncProblem problem = SyncProblem::kNone;
  std::string stream;  // the stream with the problem
  std::string detail;  // "observation.images.wrist: no frame" ...
  double t_obs = 0;
  std::vector<std::string> slow_streams;
  bool ok() const { return problem == SyncProblem::kNone; }
};

class SensorSynchronizer {
 public:
  // `streams[0]` is the reference stream (the state, whose stamp is the observation time).
  SensorSynchronizer(std::vector<std::shared_ptr<SensorBuffer>> streams, SyncOptions options);
  // Fills `out` with one array per stream (keys: the streams' keys) on success; `out` is left
  // untouched otherwise.
  SyncResult sync(double now, Sample* out) const;
  const SyncOptions& options() const { return o_; }

 private:
  std::vector<std::shared_ptr<SensorBuffer>> streams_;
  SyncOptions o_;
};

}  // namespace fluxvla::runtime
