// Internal to fluxvla::io's video code (not part of the public API): RAII owners for FFmpeg
// objects and error-message helpers. Includes FFmpeg headers, so public headers never include it.
#pragma once

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/avutil.h>
#include <libavutil/imgutils.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

#include <memory>
#include <string>

namespace fluxvla::io::internal {

struct InputFormatDeleter {
  void operator()(AVFormatContext* p) const { avformat_close_input(&p); }
};
struct CodecContextDeleter {
  void operator()(AVCodecContext* p) const { avcodec_free_context(&p); }
};
struct FrameDeleter {
  void operator()(AVFrame* p) const { av_frame_free(&p); }
};
struct PacketDeleter {
  void operator()(AVPacket* p) const { av_packet_free(&p); }
};
struct SwsDeleter {
  void operator()(SwsContext* p) const { sws_freeContext(p); }
};
// An output context: closes its AVIO (if open) and frees it.
struct OutputFormatDeleter {
  void operator()(AVFormatContext* p) const {
    if (p == nullptr) return;
    if (p->oformat != nullptr && !(p->oformat->flags & AVFMT_NOFILE)) avio_closep(&p->pb);
    avformat_free_context(p);
  }
};

using InputFormatPtr = std::unique_ptr<AVFormatContext, InputFormatDeleter>;
using OutputFormatPtr = std::unique_ptr<AVFormatContext, OutputFormatDeleter>;
using CodecContextPtr = std::unique_ptr<AVCodecContext, CodecContextDeleter>;
using FramePtr = std::unique_ptr<AVFrame, FrameDeleter>;
using PacketPtr = std::unique_ptr<AVPacket, PacketDeleter>;
using SwsPtr = std::unique_ptr<SwsContext, SwsDeleter>;

FramePtr make_frame();
PacketPtr make_packet();

// av_strerror text for an FFmpeg error code.
std::string av_error_text(int code);

// Opens `path` for demuxing and reads stream info. Throws IoError (cannot open) or FormatError
// (not a media file FFmpeg understands).
InputFormatPtr open_input(const std::string& path);

// Index of the best video stream; throws FormatError naming the file when there is none.
int find_video_stream(AVFormatContext* format, const std::string& path);

// Lowers FFmpeg's log level to errors once per process (FFmpeg logging is process-global; the
// engine does not hook it otherwise) unless FLUXVLA_FFMPEG_LOG is set in the environment.
void quiet_ffmpeg_logs();

}  // namespace fluxvla::io::internal
