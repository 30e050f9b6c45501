#include "fluxvla/data/pipeline/windows.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::data {

std::vector<WindowSpec> windows_from_delta_timestamps(
    const std::map<std::string, std::vector<double>>& deltas, double fps, double tolerance_s) {
  if (!(fps > 0)) throw ConfigError(fmt::format("delta_timestamps: fps must be > 0, got {}", fps));
  std::vector<WindowSpec> out;
  for (const auto& [key, seconds] : deltas) {
    if (seconds.empty()) throw ConfigError(fmt::format("delta_timestamps.{}: empty list", key));
    WindowSpec spec{key, {}};
    for (size_t i = 0; i < seconds.size(); ++i) {
      const double frames = seconds[i] * fps;
      const double rounded = std::round(frames);
      if (std::abs(frames - rounded) / fps > tolerance_s) {
        throw ConfigError(
            fmt::format("delta_timestamps.{}[{}]: {} s is not a multiple of 1/fps = {} s within "
                        "tolerance_s = {}",
                        key, i, seconds[i], 1.0 / fps, tolerance_s));
      }
      spec.offsets.push_back(static_cast<int64_t>(rounded));
    }
    out.push_back(std::move(spec));
  }
  return out;
}

bool WindowFrames::any_pad() const { return std::find(is_pad.begin(), is_pad.end(), true) != is_pad.end(); }

WindowFrames window_frames(int64_t anchor, int64_t length, const std::vector<int64_t>& offsets) {
  if (length <= 0 || anchor < 0 || anchor >= length) {
    throw InvalidArgument(
        fmt::format("window_frames: anchor {} outside an episode of {} frames", anchor, length));
  }
  WindowFrames w;
  w.frames.reserve(offsets.size());
  w.is_pad.reserve(offsets.size());
  for (int64_t off : offsets) {
    const int64_t f = anchor + off;
    w.frames.push_back(std::clamp<int64_t>(f, 0, length - 1));
    w.is_pad.push_back(f < 0 || f >= length);
  }
  return w;
}

}  // namespace fluxvla::data
