#include "fluxvla/io/video_concat.h"

#include <algorithm>
#include <cstring>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/io/ffmpeg_support.h"

namespace fluxvla::io {

using namespace internal;

namespace {

struct Input {
  std::string path;
  InputFormatPtr format;
  AVStream* stream = nullptr;
  int64_t frame_ticks = 0;
};

Input open_concat_input(const std::filesystem::path& path) {
  Input in;
  in.path = path.string();
  in.format = open_input(in.path);
  in.stream = in.format->streams[find_video_stream(in.format.get(), in.path)];
  const AVRational tb = in.stream->time_base;
  AVRational rate = in.stream->avg_frame_rate;
  if (rate.num <= 0 || rate.den <= 0) rate = in.stream->r_frame_rate;
  if (rate.num <= 0 || rate.den <= 0) throw FormatError(fmt::format("{}: unknown frame rate", in.path));
  // ticks per frame = (1 / rate) / tb = tb.den * rate.den / (tb.num * rate.num)
  const int64_t num = static_cast<int64_t>(tb.den) * rate.den;
  const int64_t den = static_cast<int64_t>(tb.num) * rate.num;
  if (den == 0 || num % den != 0) {
    throw FormatError(fmt::format("{}: one frame at {}/{} fps is not a whole number of {}/{} ticks", in.path,
                                  rate.num, rate.den, tb.num, tb.den));
  }
  in.frame_ticks = num / den;
  return in;
}

void check_compatible(const Input& first, const Input& in) {
  const AVCodecParameters* a = first.stream->codecpar;
  const AVCodecParameters* b = in.stream->codecpar;
  const auto fail = [&](const std::string& what) {
    throw FormatError(
        fmt::format("{}: cannot concatenate after '{}': {} differs", in.path, first.path, what));
  };
  if (a->codec_id != b->codec_id) fail("codec");
  if (a->width != b->width || a->height != b->height)
    fail(fmt::format("size ({}x{} vs {}x{})", b->width, b->height, a->width, a->height));
  if (a->format != b->format) fail("pixel format");
  if (a->extradata_size != b->extradata_size ||
      (a->extradata_size > 0 && std::memcmp(a->extradata, b->extradata, a->extradata_size) != 0)) {
    fail("codec extradata (encoder settings)");
  }
  if (av_cmp_q(first.stream->time_base, in.stream->time_base) != 0) fail("time base");
  if (first.frame_ticks != in.frame_ticks) fail("frame rate");
}

}  // namespace

std::vector<VideoSegment> concat_videos(const std::vector<std::filesystem::path>& inputs,
                                        const std::filesystem::path& output) {
  if (inputs.empty()) throw InvalidArgument("concat_videos: no inputs");
  std::vector<Input> opened;
  opened.reserve(inputs.size());
  for (const auto& p : inputs) {
    opened.push_back(open_concat_input(p));
    if (opened.size() > 1) check_compatible(opened.front(), opened.back());
  }
  const Input& first = opened.front();
  const std::filesystem::path temp = temp_path_for(output).string() + ".mp4";
  struct TempRemover {
    std::filesystem::path path;
    bool keep = false;
    ~TempRemover() {
      std::error_code ec;
      if (!keep) std::filesystem::remove(path, ec);
    }
  } remover{temp};

  AVFormatContext* raw = nullptr;
  int rc = avformat_alloc_output_context2(&raw, nullptr, "mp4", temp.c_str());
  if (rc < 0 || raw == nullptr) throw Error(fmt::format("cannot create an mp4 muxer: {}", av_error_text(rc)));
  OutputFormatPtr out(raw);
  AVStream* out_stream = avformat_new_stream(out.get(), nullptr);
  if (out_stream == nullptr) throw Error("out of memory: avformat_new_stream");
  rc = avcodec_parameters_copy(out_stream->codecpar, first.stream->codecpar);
  if (rc < 0) throw Error(fmt::format("concat: codec parameters: {}", av_error_text(rc)));
  out_stream->codecpar->codec_tag = 0;
  out_stream->time_base = first.stream->time_base;
  out_stream->avg_frame_rate = first.stream->avg_frame_rate;
  rc = avio_open(&out->pb, temp.c_str(), AVIO_FLAG_WRITE);
  if (rc < 0) throw IoError(fmt::format("cannot create '{}': {}", temp.string(), av_error_text(rc)));
  rc = avformat_write_header(out.get(), nullptr);
  if (rc < 0) throw Error(fmt::format("concat: writing the mp4 header failed: {}", av_error_text(rc)));
  const AVRational in_tb = first.stream->time_base;
  const AVRational out_tb = out_stream->time_base;

  std::vector<VideoSegment> segments;
  PacketPtr packet = make_packet();
  int64_t offset_frames = 0;
  const AVRational rate =
      first.stream->avg_frame_rate.num > 0 ? first.stream->avg_frame_rate : first.stream->r_frame_rate;
  for (Input& in : opened) {
    std::vector<int64_t> pts;
    const int64_t offset_ticks = offset_frames * in.frame_ticks;
    while (true) {
      rc = av_read_frame(in.format.get(), packet.get());
      if (rc == AVERROR_EOF) break;
      if (rc < 0) throw FormatError(fmt::format("{}: demuxing failed: {}", in.path, av_error_text(rc)));
      if (packet->stream_index != in.stream->index) {
        av_packet_unref(packet.get());
        continue;
      }
      if (packet->pts == AV_NOPTS_VALUE || packet->dts == AV_NOPTS_VALUE) {
        throw FormatError(fmt::format("{}: packet {} has no timestamp", in.path, pts.size()));
      }
      pts.push_back(packet->pts);
      packet->pts += offset_ticks;
      packet->dts += offset_ticks;
      if (packet->duration == 0) packet->duration = in.frame_ticks;
      av_packet_rescale_ts(packet.get(), in_tb, out_tb);
      packet->stream_index = 0;
      packet->pos = -1;
      rc = av_interleaved_write_frame(out.get(), packet.get());
      if (rc < 0)
        throw Error(fmt::format("concat: writing a packet of '{}' failed: {}", in.path, av_error_text(rc)));
    }
    std::sort(pts.begin(), pts.end());
    for (size_t j = 0; j < pts.size(); ++j) {
      if (pts[j] != static_cast<int64_t>(j) * in.frame_ticks) {
        throw FormatError(
            fmt::format("{}: frame {} is at pts {} but a constant frame rate from 0 puts it at {} (offsets "
                        "would not be exact)",
                        in.path, j, pts[j], static_cast<int64_t>(j) * in.frame_ticks));
      }
    }
    if (pts.empty()) throw FormatError(fmt::format("{}: no video frames", in.path));
    VideoSegment seg;
    seg.source = in.path;
    seg.num_frames = static_cast<int64_t>(pts.size());
    seg.offset_frames = offset_frames;
    seg.from_timestamp_s = static_cast<double>(offset_frames) * rate.den / rate.num;
    seg.to_timestamp_s = static_cast<double>(offset_frames + seg.num_frames) * rate.den / rate.num;
    segments.push_back(seg);
    offset_frames += seg.num_frames;
  }
  rc = av_write_trailer(out.get());
  if (rc < 0) throw IoError(fmt::format("writing '{}' failed: {}", temp.string(), av_error_text(rc)));
  avio_closep(&out->pb);
  publish_file_atomically(temp, output);
  remover.keep = true;
  return segments;
}

}  // namespace fluxvla::io
