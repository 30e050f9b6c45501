#include "fluxvla/core/timing.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "fluxvla/core/check.h"

namespace fluxvla {

double monotonic_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double unix_seconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

double percentile_sorted(const std::vector<double>& sorted, double q) {
  FLUXVLA_THROW_UNLESS(!sorted.empty(), InvalidArgument, "percentile of no samples");
  FLUXVLA_THROW_UNLESS(q >= 0.0 && q <= 1.0, InvalidArgument, "percentile q={} outside [0, 1]", q);
  const double position = q * static_cast<double>(sorted.size() - 1);
  const size_t lower = static_cast<size_t>(std::floor(position));
  const size_t upper = std::min(lower + 1, sorted.size() - 1);
  const double fraction = position - static_cast<double>(lower);
  return sorted[lower] + (sorted[upper] - sorted[lower]) * fraction;
}

LatencySummary LatencyRecorder::summary() const {
  LatencySummary s;
  if (samples_.empty()) return s;
  std::vector<double> sorted = samples_;
  std::sort(sorted.begin(), sorted.end());
  s.count = sorted.size();
  s.mean_s = std::accumulate(sorted.begin(), sorted.end(), 0.0) / static_cast<double>(sorted.size());
  s.min_s = sorted.front();
  s.max_s = sorted.back();
  s.p50_s = percentile_sorted(sorted, 0.50);
  s.p90_s = percentile_sorted(sorted, 0.90);
  s.p99_s = percentile_sorted(sorted, 0.99);
  return s;
}

std::string LatencySummary::to_string() const {
  return fmt::format("n={} mean={:.3f}ms p50={:.3f}ms p90={:.3f}ms p99={:.3f}ms max={:.3f}ms", count,
                     mean_s * 1e3, p50_s * 1e3, p90_s * 1e3, p99_s * 1e3, max_s * 1e3);
}

}  // namespace fluxvla
