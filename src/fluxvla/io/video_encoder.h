// VideoEncoder: RGB frames -> an mp4 file (FFmpeg 5.1), with LeRobot's encoding defaults.
//
// AV1 (the default) uses libsvtav1 with LeRobot's settings: yuv420p, GOP g = 2, crf = 30, stream
// rate = fps, pts from 0 (frame i at i / fps). SVT-AV1 rejects frames under 64 px in either
// dimension; those fall back to libaom-av1 (still AV1, same crf and g, cpu-used = 8 for speed).
// H.264 uses libx264 (same crf and g, x264's default preset and B-frames).
// encoder_name() says which encoder ran. Width and height must be even (yuv420p).
//
// RGB -> YUV is swscale's BT.601 limited-range conversion (bilinear chroma filter); the stream is
// left untagged, which every decoder (ours, PyAV, LeRobot) reads as BT.601.
//
// The file is written under a temporary name and published by rename in finish(), so a crash
// or an exception never leaves a truncated mp4 under the final name; destroying an unfinished
// encoder discards the temporary.
// Throws InvalidArgument (bad options or frames), Error (encoder failures), IoError (files).
// Thread-safety: one encoder per thread. SVT-AV1's banner is silenced by setting SVT_LOG=1 in
// the environment when it is not set already.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "fluxvla/core/array.h"

namespace fluxvla::io {

enum class VideoCodec { kAv1, kH264 };

struct VideoEncoderOptions {
  VideoCodec codec = VideoCodec::kAv1;
  int fps = 30;  // frames per second; the stream's frame rate and pts step
  int crf = 30;  // constant rate factor (quality; lower is better)
  int gop = 2;   // keyframe interval g (LeRobot: 2 for fast random access)
  std::optional<std::string>
      preset;           // encoder preset ("8" for SVT-AV1, "medium" for x264); encoder default if unset
  int num_threads = 0;  // encoder threads (0: encoder default)
};

class VideoEncoder {
 public:
  // Opens an encoder for width x height frames. Throws InvalidArgument for odd or non-positive
  // sizes, fps / crf / gop out of range, or no suitable encoder in this FFmpeg build.
  VideoEncoder(const std::filesystem::path& path, int width, int height,
               const VideoEncoderOptions& options = {});
  ~VideoEncoder();
  VideoEncoder(const VideoEncoder&) = delete;
  VideoEncoder& operator=(const VideoEncoder&) = delete;

  // One frame uint8 [H, W, 3], or several uint8 [N, H, W, 3].
  void add_frame(const Array& rgb);
  void add_frames(const Array& rgb);
  // Flushes, writes the trailer and publishes the file. Further calls throw.
  void finish();

  const std::string& encoder_name() const;
  int64_t num_frames() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Encodes uint8 [N, H, W, 3] frames to `path`; returns the encoder's name.
std::string encode_video(const std::filesystem::path& path, const Array& frames,
                         const VideoEncoderOptions& options = {});

}  // namespace fluxvla::io
