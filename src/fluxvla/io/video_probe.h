// probe_video: what a media file holds (container, streams, codecs, frame counts, timestamps),
// read by demuxing only (no decoding). Used by `fluxvla io inspect` and by tests.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace fluxvla::io {

struct MediaStreamInfo {
  int index = 0;
  std::string type;   // "video", "audio", "data", ...
  std::string codec;  // FFmpeg codec name: "av1", "h264", ...
  int width = 0;      // video only
  int height = 0;
  std::string pix_fmt;  // "yuv420p" (video only)
  double fps = 0;       // average frame rate (0 when unknown)
  int64_t time_base_num = 0;
  int64_t time_base_den = 0;
  int64_t num_frames = 0;  // packets counted by demuxing
  int64_t num_keyframes = 0;
  double start_s = 0;                // smallest pts, seconds
  double end_s = 0;                  // largest pts + that packet's duration, seconds
  std::vector<double> timestamps_s;  // every packet's pts in seconds, sorted (with_timestamps only)
};

struct MediaFileInfo {
  std::string path;
  std::string format;  // "mov,mp4,m4a,3gp,3g2,mj2"
  double duration_s = 0;
  int64_t size_bytes = 0;
  std::vector<MediaStreamInfo> streams;
};

// Throws IoError / FormatError (naming the file) when it cannot be opened or demuxed.
MediaFileInfo probe_video(const std::filesystem::path& path, bool with_timestamps = true);

}  // namespace fluxvla::io
