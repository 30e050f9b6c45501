#include "fluxvla/io/ffmpeg_support.h"

#include <cerrno>
#include <cstdlib>
#include <mutex>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::io::internal {

FramePtr make_frame() {
  FramePtr f(av_frame_alloc());
  if (!f) throw Error("out of memory: av_frame_alloc");
  return f;
}

PacketPtr make_packet() {
  PacketPtr p(av_packet_alloc());
  if (!p) throw Error("out of memory: av_packet_alloc");
  return p;
}

std::string av_error_text(int code) {
  char buffer[AV_ERROR_MAX_STRING_SIZE] = {0};
  av_strerror(code, buffer, sizeof(buffer));
  return buffer;
}

void quiet_ffmpeg_logs() {
  static std::once_flag once;
  std::call_once(once, [] {
    if (std::getenv("FLUXVLA_FFMPEG_LOG") == nullptr) av_log_set_level(AV_LOG_ERROR);
  });
}

InputFormatPtr open_input(const std::string& path) {
  quiet_ffmpeg_logs();
  AVFormatContext* raw = nullptr;
  const int rc = avformat_open_input(&raw, path.c_str(), nullptr, nullptr);
  if (rc < 0) {
    if (rc == AVERROR(ENOENT) || rc == AVERROR(EACCES) || rc == AVERROR(EISDIR)) {
      throw IoError(fmt::format("cannot open '{}': {}", path, av_error_text(rc)));
    }
    throw FormatError(fmt::format("{}: not a readable media file: {}", path, av_error_text(rc)));
  }
  InputFormatPtr format(raw);
  const int info_rc = avformat_find_stream_info(format.get(), nullptr);
  if (info_rc < 0) {
    throw FormatError(fmt::format("{}: cannot read stream info: {}", path, av_error_text(info_rc)));
  }
  return format;
}

int find_video_stream(AVFormatContext* format, const std::string& path) {
  const int index = av_find_best_stream(format, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
  if (index < 0) throw FormatError(fmt::format("{}: no video stream", path));
  return index;
}

}  // namespace fluxvla::io::internal
