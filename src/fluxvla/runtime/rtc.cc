#include "fluxvla/runtime/rtc.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::runtime {

void RtcOptions::validate() const {
  if (!(max_guidance_weight > 0))
    throw ConfigError(fmt::format("max_guidance_weight: must be > 0, got {}", max_guidance_weight));
  if (prefix_steps < 0) throw ConfigError(fmt::format("prefix_steps: must be >= 0, got {}", prefix_steps));
}

AlignedPrefix align_previous_chunk(const Array& previous, double t_ref, double t_query, double period_s,
                                   int64_t rows) {
  if (previous.ndim() != 2 || previous.dim(0) < 1 || previous.dtype() != DType::kFloat32)
    throw InvalidArgument(fmt::format("align_previous_chunk: previous chunk must be float32 [H, D], got {}",
                                      previous.describe()));
  if (!(period_s > 0) || rows < 1 || !std::isfinite(t_ref) || !std::isfinite(t_query))
    throw InvalidArgument(fmt::format("align_previous_chunk: period {} s, rows {}, t_ref {}, t_query {}",
                                      period_s, rows, t_ref, t_query));
  const double delta = (t_query - t_ref) / period_s;
  // A query stamped a hair before the chunk (clock rounding) counts as aligned.
  if (delta < -1e-6)
    throw InvalidArgument(fmt::format(
        "align_previous_chunk: the query time {:.6f} s precedes the previous chunk's start {:.6f} s", t_query,
        t_ref));
  const double shift = std::max(delta, 0.0);
  const int64_t h = previous.dim(0);
  const int64_t d = previous.dim(1);
  AlignedPrefix out;
  out.delta = delta;
  const double last = static_cast<double>(h - 1);
  out.remaining = shift <= last + 1e-9 ? static_cast<int64_t>(std::floor(last - shift + 1e-9)) + 1 : 0;
  out.prefix = Array::zeros(DType::kFloat32, {rows, d});
  const std::span<const float> p = previous.span<float>();
  std::span<float> o = out.prefix.mutable_span<float>();
  for (int64_t j = 0; j < rows; ++j) {
    const double x = std::min(shift + static_cast<double>(j), last);
    const int64_t i0 = std::min(static_cast<int64_t>(std::floor(x)), h - 1);
    const int64_t i1 = std::min(i0 + 1, h - 1);
    const double frac = x - static_cast<double>(i0);
    for (int64_t c = 0; c < d; ++c) {
      const double a = p[i0 * d + c];
      const double b = p[i1 * d + c];
      o[j * d + c] = static_cast<float>(a + frac * (b - a));
    }
  }
  return out;
}

int64_t delay_steps(double delay_s, double period_s) {
  if (!(delay_s > 0)) return 0;
  return static_cast<int64_t>(std::ceil(delay_s / period_s - 1e-9));
}

}  // namespace fluxvla::runtime
