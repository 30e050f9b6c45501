// Monotonic timing and latency summaries.
//
// Stopwatch reads std::chrono::steady_clock. LatencyRecorder keeps every sample (preallocate
// with reserve() on real-time paths) and summarizes with percentiles interpolated linearly
// between order statistics (numpy's default "linear" method).
#pragma once

#include <chrono>
#include <cstddef>
#include <string>
#include <vector>

namespace fluxvla {

// Seconds on the monotonic clock since an arbitrary epoch.
double monotonic_seconds();
// Seconds since the Unix epoch on the wall clock (timestamps other processes and hosts read).
double unix_seconds();

class Stopwatch {
 public:
  Stopwatch() : start_(std::chrono::steady_clock::now()) {}
  void restart() { start_ = std::chrono::steady_clock::now(); }
  double elapsed_s() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  std::chrono::steady_clock::time_point start_;
};

struct LatencySummary {
  size_t count = 0;
  double mean_s = 0, min_s = 0, p50_s = 0, p90_s = 0, p99_s = 0, max_s = 0;
  // "n=100 mean=1.23ms p50=1.20ms p90=1.40ms p99=1.90ms max=2.10ms"
  std::string to_string() const;
};

// q in [0, 1]; `sorted` ascending and non-empty.
double percentile_sorted(const std::vector<double>& sorted, double q);

class LatencyRecorder {
 public:
  void reserve(size_t n) { samples_.reserve(n); }
  void add(double seconds) { samples_.push_back(seconds); }
  void clear() { samples_.clear(); }
  size_t count() const { return samples_.size(); }
  const std::vector<double>& samples() const { return samples_; }
  LatencySummary summary() const;  // all zero when empty

 private:
  std::vector<double> samples_;
};

}  // namespace fluxvla
