// Episode-aware temporal windows (DESIGN.md section 5, issue 5 "Windows").
//
// A window of a key is a list of frame offsets relative to the anchor frame t: observation
// history [-2, -1, 0], an action chunk [0 .. H-1] (or [1 .. H] with anchor offset 1), frame
// windows for video models. Offsets come from LeRobot-style `delta_timestamps` (seconds) or are
// given directly. LeRobot's semantics: an offset whose frame falls outside the anchor's episode
// is clamped to the episode's first / last frame and marked padded in `<key>_is_pad`; windows
// never read across an episode boundary.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace fluxvla::data {

struct WindowSpec {
  std::string key;
  std::vector<int64_t> offsets;  // frames relative to the anchor, in order
};

// delta_timestamps {key: [seconds...]} -> offsets round(dt * fps). Each dt must be a multiple of
// 1/fps within tolerance_s (LeRobot's check); otherwise ConfigError naming the key and value.
std::vector<WindowSpec> windows_from_delta_timestamps(
    const std::map<std::string, std::vector<double>>& deltas, double fps, double tolerance_s);

struct WindowFrames {
  std::vector<int64_t> frames;  // frame indices within the episode, clamped into [0, length)
  std::vector<bool> is_pad;     // true where the offset fell outside the episode
  bool any_pad() const;
};

// Frames of `offsets` around `anchor` in an episode of `length` frames (anchor in [0, length)).
WindowFrames window_frames(int64_t anchor, int64_t length, const std::vector<int64_t>& offsets);

}  // namespace fluxvla::data
