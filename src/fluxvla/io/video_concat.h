// concat_videos: joins per-episode mp4 files into one file by stream copy (no re-encoding), as
// LeRobot v3 stores videos, and returns each input's exact place in the result.
//
// Offsets are counted in frames: input k starts at offset_frames(k) = sum of the frame counts
// before it, and its frames keep their spacing, so frame j of input k sits at
// (offset_frames(k) + j) / fps in the output. from_timestamp_s = offset_frames / fps is
// computed from integers (no accumulated float drift, the upstream pain point), and the pts in
// the file are exact integers in the stream time base.
//
// Requirements (FormatError naming the offending input otherwise): every input has one video
// stream (other streams are dropped) with the same codec, size, pixel format, codec extradata,
// time base and frame rate as the first; its frames are at pts 0, d, 2d, ... (constant frame
// rate from 0, d = one frame in the time base, an integer). Files written by VideoEncoder and by
// LeRobot satisfy this.
// The output is written under a temporary name and renamed into place (atomic).
// Thread-safety: free function, no shared state.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace fluxvla::io {

struct VideoSegment {
  std::string source;
  int64_t num_frames = 0;
  int64_t offset_frames = 0;    // frames before this segment in the output
  double from_timestamp_s = 0;  // offset_frames / fps
  double to_timestamp_s = 0;    // (offset_frames + num_frames) / fps
};

// Throws InvalidArgument for an empty input list, FormatError / IoError as above.
std::vector<VideoSegment> concat_videos(const std::vector<std::filesystem::path>& inputs,
                                        const std::filesystem::path& output);

}  // namespace fluxvla::io
