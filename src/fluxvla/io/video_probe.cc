#include "fluxvla/io/video_probe.h"

#include <algorithm>
#include <limits>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/io/ffmpeg_support.h"

namespace fluxvla::io {

using namespace internal;

MediaFileInfo probe_video(const std::filesystem::path& path, bool with_timestamps) {
  const std::string name = path.string();
  InputFormatPtr format = open_input(name);
  MediaFileInfo info;
  info.path = name;
  info.format = format->iformat->name;
  info.duration_s =
      format->duration == AV_NOPTS_VALUE ? 0.0 : static_cast<double>(format->duration) / AV_TIME_BASE;
  std::error_code ec;
  info.size_bytes = static_cast<int64_t>(std::filesystem::file_size(path, ec));
  std::vector<int64_t> min_pts(format->nb_streams, std::numeric_limits<int64_t>::max());
  std::vector<int64_t> max_end(format->nb_streams, std::numeric_limits<int64_t>::min());
  std::vector<std::vector<int64_t>> pts(format->nb_streams);
  for (unsigned i = 0; i < format->nb_streams; ++i) {
    const AVStream* st = format->streams[i];
    MediaStreamInfo s;
    s.index = static_cast<int>(i);
    const char* type = av_get_media_type_string(st->codecpar->codec_type);
    s.type = type ? type : "unknown";
    s.codec = avcodec_get_name(st->codecpar->codec_id);
    if (st->codecpar->codec_type == AVMEDIA_TYPE_VIDEO) {
      s.width = st->codecpar->width;
      s.height = st->codecpar->height;
      const char* pf = av_get_pix_fmt_name(static_cast<AVPixelFormat>(st->codecpar->format));
      s.pix_fmt = pf ? pf : "unknown";
      if (st->avg_frame_rate.num > 0 && st->avg_frame_rate.den > 0) s.fps = av_q2d(st->avg_frame_rate);
    }
    s.time_base_num = st->time_base.num;
    s.time_base_den = st->time_base.den;
    info.streams.push_back(std::move(s));
  }
  PacketPtr packet = make_packet();
  while (true) {
    const int rc = av_read_frame(format.get(), packet.get());
    if (rc == AVERROR_EOF) break;
    if (rc < 0) throw FormatError(fmt::format("{}: demuxing failed: {}", name, av_error_text(rc)));
    const int si = packet->stream_index;
    if (si >= 0 && si < static_cast<int>(info.streams.size())) {
      MediaStreamInfo& s = info.streams[si];
      ++s.num_frames;
      if (packet->flags & AV_PKT_FLAG_KEY) ++s.num_keyframes;
      const int64_t p = packet->pts != AV_NOPTS_VALUE ? packet->pts : packet->dts;
      if (p != AV_NOPTS_VALUE) {
        min_pts[si] = std::min(min_pts[si], p);
        max_end[si] = std::max(max_end[si], p + packet->duration);
        if (with_timestamps) pts[si].push_back(p);
      }
    }
    av_packet_unref(packet.get());
  }
  for (size_t i = 0; i < info.streams.size(); ++i) {
    MediaStreamInfo& s = info.streams[i];
    const double tb = static_cast<double>(s.time_base_num) / static_cast<double>(s.time_base_den);
    if (min_pts[i] != std::numeric_limits<int64_t>::max()) {
      s.start_s = static_cast<double>(min_pts[i]) * tb;
      s.end_s = static_cast<double>(max_end[i]) * tb;
    }
    std::sort(pts[i].begin(), pts[i].end());
    s.timestamps_s.reserve(pts[i].size());
    for (const int64_t p : pts[i]) s.timestamps_s.push_back(static_cast<double>(p) * tb);
  }
  return info;
}

}  // namespace fluxvla::io
