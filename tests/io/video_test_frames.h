// Test frames for the video tests: a smooth gradient (so yuv420p + codec error is small and
// stable) with a 16x16 block in the top-left corner whose grey level encodes the frame index,
// so a decoded frame tells which source frame it is.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdlib>

#include "fluxvla/core/array.h"

namespace fluxvla::io::testing_video {

inline constexpr int kLevels = 12;  // frame index is encoded modulo kLevels

inline uint8_t level_of(int64_t frame) { return static_cast<uint8_t>(20 + 20 * (frame % kLevels)); }

// uint8 [n, h, w, 3]
inline Array make_frames(int64_t n, int height, int width, int64_t first_index = 0) {
  Array frames = Array::zeros(DType::kUInt8, {n, height, width, 3});
  auto px = frames.mutable_span<uint8_t>();
  for (int64_t f = 0; f < n; ++f) {
    for (int y = 0; y < height; ++y) {
      for (int x = 0; x < width; ++x) {
        uint8_t* p = &px[((f * height + y) * width + x) * 3];
        if (x < 16 && y < 16) {
          p[0] = p[1] = p[2] = level_of(first_index + f);
        } else {
          p[0] = static_cast<uint8_t>(40 + 160.0 * x / width);
          p[1] = static_cast<uint8_t>(40 + 160.0 * y / height);
          p[2] = static_cast<uint8_t>(120 + 60 * std::sin(0.1 * (x + y)));
        }
      }
    }
  }
  return frames;
}

// Frame index modulo kLevels encoded in decoded frame `i` of `frames` (uint8 [N, H, W, 3]).
inline int decoded_level(const Array& frames, int64_t i) {
  const int64_t h = frames.dim(1), w = frames.dim(2);
  const auto px = frames.span<uint8_t>();
  double sum = 0;
  for (int y = 4; y < 12; ++y) {
    for (int x = 4; x < 12; ++x) sum += px[((i * h + y) * w + x) * 3 + 1];
  }
  const double mean = sum / 64.0;
  return static_cast<int>(std::lround((mean - 20.0) / 20.0));
}

// Mean and max absolute difference over the whole frames.
struct Diff {
  double mean = 0;
  int max = 0;
};
inline Diff frame_diff(const Array& a, const Array& b) {
  const auto pa = a.span<uint8_t>();
  const auto pb = b.span<uint8_t>();
  Diff d;
  double sum = 0;
  for (size_t i = 0; i < pa.size(); ++i) {
    const int e = std::abs(int(pa[i]) - int(pb[i]));
    sum += e;
    if (e > d.max) d.max = e;
  }
  d.mean = sum / static_cast<double>(pa.size());
  return d;
}

}  // namespace fluxvla::io::testing_video
