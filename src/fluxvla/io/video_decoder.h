// VideoDecoder: RGB frames of one video file at requested timestamps (FFmpeg 5.1).
//
// Timestamps are seconds on the stream's clock (pts * time_base), as LeRobot queries them:
// for a v2.1 per-episode file the parquet `timestamp`, for a v3 concatenated file
// `from_timestamp + timestamp`. For each request the decoder returns the decoded frame whose
// timestamp is nearest; when that frame is farther than `tolerance_s` it throws FormatError
// naming the file, the requested timestamp and the nearest frame's timestamp.
//
// Access pattern: requests are served in ascending time order (results keep the caller's
// order). The decoder seeks only when it must — the first request, a request earlier than the
// current position, or one whose keyframe (from the container index) lies beyond the packets
// already read — and otherwise decodes forward, across calls too: consecutive calls on an open
// decoder (a sliding window, an epoch in order) cost no seek. Only frames that are returned are
// converted to RGB. A frame requested twice is converted once.
// Seeking is frame-accurate: after a seek that lands past the target (B-frames: a keyframe's
// dts precedes its pts), it seeks again to the previous keyframe.
//
// Colour: YUV -> RGB with swscale (bilinear, as PyAV and torchvision use), BT.601 matrix unless
// the stream is tagged BT.709 / BT.2020, limited range unless tagged full range.
//
// Errors: IoError (cannot open), FormatError (not a video, corrupt packets, timestamp outside
// tolerance). After any exception the decoder stays usable: the next call seeks afresh.
// Thread-safety: one VideoDecoder per thread (FFmpeg codec contexts are not shareable). Real-time:
// allocates per call (the output array); decoding allocates inside FFmpeg.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>

#include "fluxvla/core/array.h"

namespace fluxvla::io {

struct VideoDecoderOptions {
  double tolerance_s = 1e-4;  // LeRobot's default tolerance_s
  int num_threads = 1;        // decoder threads; 0 lets FFmpeg choose (one per core)
  // Fail on any bitstream damage (FFmpeg's AV_EF_EXPLODE) instead of returning frames with
  // concealed errors. Off by default, as PyAV / LeRobot decode.
  bool strict = false;
};

struct VideoStreamSummary {
  std::string codec;    // "av1", "h264"
  std::string decoder;  // "libdav1d", "h264"
  int width = 0;
  int height = 0;
  std::string pix_fmt;
  double fps = 0;  // average frame rate
  double time_base_s = 0;
  int64_t num_index_entries = 0;  // container index entries (mp4: one per frame)
};

struct VideoDecoderStats {
  int64_t seeks = 0;
  int64_t packets_read = 0;
  int64_t frames_decoded = 0;
  int64_t frames_converted = 0;
};

class VideoDecoder {
 public:
  // Opens `path` (the best video stream). Throws IoError / FormatError.
  explicit VideoDecoder(const std::filesystem::path& path, const VideoDecoderOptions& options = {});
  ~VideoDecoder();
  VideoDecoder(VideoDecoder&&) noexcept;
  VideoDecoder& operator=(VideoDecoder&&) noexcept;

  const std::string& path() const;
  const VideoStreamSummary& summary() const;
  const VideoDecoderStats& stats() const;

  // uint8 [N, H, W, 3] RGB; row i is the frame nearest to timestamps_s[i].
  Array decode_at(std::span<const double> timestamps_s);
  // Writes into `out` (writable uint8 [N, H, W, 3], N = timestamps_s.size()).
  void decode_into(std::span<const double> timestamps_s, Array* out);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fluxvla::io
