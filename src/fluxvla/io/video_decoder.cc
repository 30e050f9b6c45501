#include "fluxvla/io/video_decoder.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <deque>
#include <numeric>
#include <vector>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/io/ffmpeg_support.h"

namespace fluxvla::io {

using namespace internal;

struct VideoDecoder::Impl {
  std::string path;
  VideoDecoderOptions options;
  InputFormatPtr format;
  CodecContextPtr codec;
  SwsPtr sws;
  AVStream* stream = nullptr;
  int stream_index = -1;
  double time_base_s = 0;
  VideoStreamSummary summary;
  VideoDecoderStats stats;
  PacketPtr packet = make_packet();
  // Decoding state: `cur` is the newest decoded frame, `prev` the one before it.
  FramePtr prev = make_frame();
  FramePtr cur = make_frame();
  FramePtr next = make_frame();
  bool have_prev = false;
  bool have_cur = false;
  bool positioned = false;  // false: the next request must seek
  bool flushing = false;    // sent the null packet
  bool eof = false;         // decoder drained
  int64_t last_read_dts = AV_NOPTS_VALUE;
  // Packets read ahead after a seek (see read_ahead_after_seek), sent before reading more.
  std::deque<PacketPtr> queue;
  bool read_ahead_pending = false;
  double read_ahead_target_s = 0;
  // The container index holds dts; a frame's pts can trail its dts by the reorder delay
  // (B-frames). Seek decisions look this far before the target. Grows with observed pts - dts.
  int64_t reorder_ticks = 0;
  int64_t first_dts_after_seek = AV_NOPTS_VALUE;
  // Conversion state.
  int sws_format = -1;
  int sws_colorspace = -1;
  int sws_range = -1;

  static double frame_time(const AVFrame* f, double tb) {
    const int64_t p = f->pts != AV_NOPTS_VALUE ? f->pts : f->best_effort_timestamp;
    return static_cast<double>(p) * tb;
  }
  double time_of(const AVFrame* f) const { return frame_time(f, time_base_s); }

  void open(const std::filesystem::path& file, const VideoDecoderOptions& opts) {
    path = file.string();
    options = opts;
    if (!(options.tolerance_s >= 0)) {
      throw InvalidArgument(
          fmt::format("VideoDecoderOptions.tolerance_s = {}: must be >= 0", options.tolerance_s));
    }
    if (options.num_threads < 0) {
      throw InvalidArgument(
          fmt::format("VideoDecoderOptions.num_threads = {}: must be >= 0", options.num_threads));
    }
    format = open_input(path);
    stream_index = find_video_stream(format.get(), path);
    stream = format->streams[stream_index];
    for (unsigned i = 0; i < format->nb_streams; ++i) {
      if (static_cast<int>(i) != stream_index) format->streams[i]->discard = AVDISCARD_ALL;
    }
    time_base_s = av_q2d(stream->time_base);
    const AVCodec* decoder = nullptr;
    if (stream->codecpar->codec_id == AV_CODEC_ID_AV1) decoder = avcodec_find_decoder_by_name("libdav1d");
    if (decoder == nullptr) decoder = avcodec_find_decoder(stream->codecpar->codec_id);
    if (decoder == nullptr) {
      throw FormatError(
          fmt::format("{}: no decoder for codec '{}'", path, avcodec_get_name(stream->codecpar->codec_id)));
    }
    codec.reset(avcodec_alloc_context3(decoder));
    if (!codec) throw Error("out of memory: avcodec_alloc_context3");
    int rc = avcodec_parameters_to_context(codec.get(), stream->codecpar);
    if (rc < 0) throw FormatError(fmt::format("{}: bad codec parameters: {}", path, av_error_text(rc)));
    codec->thread_count = options.num_threads;
    codec->pkt_timebase = stream->time_base;
    if (options.strict) codec->err_recognition |= AV_EF_EXPLODE;
    rc = avcodec_open2(codec.get(), decoder, nullptr);
    if (rc < 0)
      throw FormatError(
          fmt::format("{}: cannot open decoder {}: {}", path, decoder->name, av_error_text(rc)));
    if (codec->width <= 0 || codec->height <= 0) {
      throw FormatError(fmt::format("{}: video stream has no frame size", path));
    }
    summary.codec = avcodec_get_name(stream->codecpar->codec_id);
    summary.decoder = decoder->name;
    summary.width = codec->width;
    summary.height = codec->height;
    const char* pf = av_get_pix_fmt_name(codec->pix_fmt);
    summary.pix_fmt = pf ? pf : "unknown";
    summary.fps = stream->avg_frame_rate.den > 0 ? av_q2d(stream->avg_frame_rate) : 0.0;
    summary.time_base_s = time_base_s;
    summary.num_index_entries = avformat_index_get_entries_count(stream);
    if (summary.fps > 0 && codec->has_b_frames > 0) {
      reorder_ticks = static_cast<int64_t>(std::ceil(codec->has_b_frames / (summary.fps * time_base_s)));
    }
  }

  void seek_to(int64_t target_pts, double target_s) {
    ++stats.seeks;
    const int rc = av_seek_frame(format.get(), stream_index, target_pts, AVSEEK_FLAG_BACKWARD);
    if (rc < 0) {
      // Before the first keyframe or an unseekable stream: restart from the beginning.
      const int rc2 = avformat_seek_file(format.get(), stream_index, INT64_MIN, INT64_MIN, INT64_MIN, 0);
      if (rc2 < 0) throw FormatError(fmt::format("{}: seek failed: {}", path, av_error_text(rc2)));
    }
    avcodec_flush_buffers(codec.get());
    av_frame_unref(prev.get());
    av_frame_unref(cur.get());
    have_prev = have_cur = false;
    flushing = eof = false;
    last_read_dts = AV_NOPTS_VALUE;
    first_dts_after_seek = AV_NOPTS_VALUE;
    queue.clear();
    read_ahead_pending = true;
    read_ahead_target_s = target_s;
    positioned = true;
  }

  // Reads the next packet of our stream into `out`; false at end of file.
  bool read_packet(AVPacket* out) {
    while (true) {
      const int rc = av_read_frame(format.get(), out);
      if (rc == AVERROR_EOF) return false;
      if (rc < 0) throw FormatError(fmt::format("{}: demuxing failed: {}", path, av_error_text(rc)));
      if (out->stream_index != stream_index) {
        av_packet_unref(out);
        continue;
      }
      ++stats.packets_read;
      last_read_dts = out->dts;
      if (first_dts_after_seek == AV_NOPTS_VALUE) first_dts_after_seek = out->dts;
      if (out->pts != AV_NOPTS_VALUE && out->dts != AV_NOPTS_VALUE) {
        reorder_ticks = std::max(reorder_ticks, out->pts - out->dts);
      }
      return true;
    }
  }

  // The container index holds dts, so a seek can land on a keyframe earlier than the last one
  // whose pts <= target (always with B-frames / a reorder delay). Read packets up to the first
  // one displayed after the target and start decoding at the last keyframe displayed at or
  // before the target: every frame from there on decodes from it, and no earlier frame can be
  // nearer to the target.
  void read_ahead_after_seek() {
    read_ahead_pending = false;
    ptrdiff_t best_key = -1;
    while (true) {
      PacketPtr p = make_packet();
      if (!read_packet(p.get())) break;
      const bool has_pts = p->pts != AV_NOPTS_VALUE;
      const double pt = has_pts ? static_cast<double>(p->pts) * time_base_s : 0.0;
      if ((p->flags & AV_PKT_FLAG_KEY) && has_pts && pt <= read_ahead_target_s) {
        best_key = static_cast<ptrdiff_t>(queue.size());
      }
      queue.push_back(std::move(p));
      if (has_pts && pt > read_ahead_target_s) break;
    }
    if (best_key > 0) queue.erase(queue.begin(), queue.begin() + best_key);
  }

  // Decodes one more frame into `cur` (shifting cur to prev). Returns false at end of stream.
  bool decode_next() {
    while (true) {
      int rc = avcodec_receive_frame(codec.get(), next.get());
      if (rc == 0) {
        ++stats.frames_decoded;
        av_frame_unref(prev.get());
        std::swap(prev, cur);
        std::swap(cur, next);
        have_prev = have_cur;
        have_cur = true;
        return true;
      }
      if (rc == AVERROR_EOF) {
        eof = true;
        return false;
      }
      if (rc != AVERROR(EAGAIN)) {
        throw FormatError(
            fmt::format("{}: decoding failed after dts {}: {}", path, last_read_dts, av_error_text(rc)));
      }
      if (flushing) {
        eof = true;
        return false;
      }
      // Feed one packet of our stream (or the flush packet at end of file).
      if (read_ahead_pending) read_ahead_after_seek();
      bool have_packet = false;
      if (!queue.empty()) {
        av_packet_move_ref(packet.get(), queue.front().get());
        queue.pop_front();
        have_packet = true;
      } else {
        have_packet = read_packet(packet.get());
      }
      if (!have_packet) {
        flushing = true;
        rc = avcodec_send_packet(codec.get(), nullptr);
        if (rc < 0 && rc != AVERROR_EOF) {
          throw FormatError(fmt::format("{}: flushing the decoder failed: {}", path, av_error_text(rc)));
        }
        continue;
      }
      rc = avcodec_send_packet(codec.get(), packet.get());
      const int64_t pts = packet->pts;
      av_packet_unref(packet.get());
      if (rc < 0) {
        throw FormatError(fmt::format("{}: corrupt packet at t={:.6f}s: {}", path,
                                      static_cast<double>(pts) * time_base_s, av_error_text(rc)));
      }
    }
  }

  // Whether reaching `target_pts` from the current position is better done by seeking.
  bool should_seek(double t, int64_t target_pts) const {
    if (!positioned) return true;
    if (have_cur && time_of(cur.get()) > t + options.tolerance_s) {
      // Already past: only prev can still match.
      return !(have_prev && time_of(prev.get()) <= t + options.tolerance_s &&
               time_of(prev.get()) >= t - options.tolerance_s);
    }
    if (eof) return false;
    const int n = avformat_index_get_entries_count(stream);
    if (n > 0) {
      const int k = av_index_search_timestamp(stream, target_pts - reorder_ticks, AVSEEK_FLAG_BACKWARD);
      if (k < 0) return false;
      if (last_read_dts == AV_NOPTS_VALUE) return false;
      // Skip ahead when the target's keyframe lies beyond the next unread packet.
      const int j = av_index_search_timestamp(stream, last_read_dts, AVSEEK_FLAG_BACKWARD | AVSEEK_FLAG_ANY);
      return j >= 0 && k > j + 1;
    }
    return have_cur && t - time_of(cur.get()) > 1.0;  // no index: seek for jumps over a second
  }

  void convert(const AVFrame* frame, uint8_t* dst) {
    const int colorspace = frame->colorspace == AVCOL_SPC_BT709        ? SWS_CS_ITU709
                           : frame->colorspace == AVCOL_SPC_BT2020_NCL ? SWS_CS_BT2020
                           : frame->colorspace == AVCOL_SPC_BT2020_CL  ? SWS_CS_BT2020
                                                                       : SWS_CS_DEFAULT;
    const int full_range = frame->color_range == AVCOL_RANGE_JPEG ? 1 : 0;
    if (!sws || sws_format != frame->format || sws_colorspace != colorspace || sws_range != full_range) {
      sws.reset(sws_getContext(frame->width, frame->height, static_cast<AVPixelFormat>(frame->format),
                               frame->width, frame->height, AV_PIX_FMT_RGB24, SWS_BILINEAR, nullptr, nullptr,
                               nullptr));
      if (!sws)
        throw FormatError(fmt::format("{}: cannot convert pixel format {} to RGB", path, frame->format));
      const int* coefficients = sws_getCoefficients(colorspace);
      sws_setColorspaceDetails(sws.get(), coefficients, full_range, sws_getCoefficients(SWS_CS_DEFAULT), 1, 0,
                               1 << 16, 1 << 16);
      sws_format = frame->format;
      sws_colorspace = colorspace;
      sws_range = full_range;
    }
    if (frame->width != summary.width || frame->height != summary.height) {
      throw FormatError(fmt::format("{}: frame size changed mid-stream to {}x{} (opened as {}x{})", path,
                                    frame->width, frame->height, summary.width, summary.height));
    }
    uint8_t* dst_planes[4] = {dst, nullptr, nullptr, nullptr};
    int dst_strides[4] = {summary.width * 3, 0, 0, 0};
    sws_scale(sws.get(), frame->data, frame->linesize, 0, frame->height, dst_planes, dst_strides);
    ++stats.frames_converted;
  }

  [[noreturn]] void fail_tolerance(double t, double nearest) const {
    throw FormatError(fmt::format(
        "{}: no frame within tolerance_s={} of requested timestamp {:.6f}s; nearest frame is at {:.6f}s "
        "(|diff| = {:.6f}s)",
        path, options.tolerance_s, t, nearest, std::abs(nearest - t)));
  }

  void decode_into(std::span<const double> timestamps, Array* out) {
    const int64_t n = static_cast<int64_t>(timestamps.size());
    if (out == nullptr || out->dtype() != DType::kUInt8 || out->ndim() != 4 || out->dim(0) != n ||
        out->dim(1) != summary.height || out->dim(2) != summary.width || out->dim(3) != 3) {
      throw InvalidArgument(fmt::format("{}: decode_into needs uint8 [{}, {}, {}, 3], got {}", path, n,
                                        summary.height, summary.width, out ? out->describe() : "null"));
    }
    for (const double t : timestamps) {
      if (!std::isfinite(t))
        throw InvalidArgument(fmt::format("{}: requested timestamp {} is not finite", path, t));
    }
    std::vector<size_t> order(timestamps.size());
    std::iota(order.begin(), order.end(), size_t{0});
    std::stable_sort(order.begin(), order.end(),
                     [&](size_t a, size_t b) { return timestamps[a] < timestamps[b]; });
    uint8_t* base = static_cast<uint8_t*>(out->raw_mutable());
    const size_t frame_bytes = static_cast<size_t>(summary.width) * summary.height * 3;
    try {
      const uint8_t* last_row = nullptr;
      int64_t last_row_pts = AV_NOPTS_VALUE;
      for (const size_t i : order) {
        const double t = timestamps[i];
        const double tol = options.tolerance_s;
        const int64_t target_pts = static_cast<int64_t>(std::floor(t / time_base_s + 1e-6));
        if (should_seek(t, target_pts)) {
          seek_to(target_pts - reorder_ticks, t);
          for (int attempt = 0;; ++attempt) {
            if (!decode_next()) break;
            if (time_of(cur.get()) <= t + tol || attempt >= 4 || first_dts_after_seek == AV_NOPTS_VALUE)
              break;
            // Landed past the target (its keyframe's dts precedes the target): go one keyframe back.
            const int64_t back = first_dts_after_seek - 1;
            if (back < 0 && first_dts_after_seek <= 0) break;
            seek_to(back, t);
          }
        }
        // Decode until the newest frame reaches the target (or the stream ends).
        while ((!have_cur || time_of(cur.get()) < t) && !eof) {
          if (!decode_next()) break;
        }
        if (!have_cur) throw FormatError(fmt::format("{}: no frame could be decoded near {:.6f}s", path, t));
        const AVFrame* best = cur.get();
        if (have_prev && std::abs(time_of(prev.get()) - t) <= std::abs(time_of(cur.get()) - t))
          best = prev.get();
        const double best_t = time_of(best);
        if (std::abs(best_t - t) > tol) {
          positioned = positioned && !eof;
          fail_tolerance(t, best_t);
        }
        uint8_t* row = base + i * frame_bytes;
        const int64_t best_pts = best->pts != AV_NOPTS_VALUE ? best->pts : best->best_effort_timestamp;
        if (last_row != nullptr && best_pts == last_row_pts) {
          std::memcpy(row, last_row, frame_bytes);
        } else {
          convert(best, row);
        }
        last_row = row;
        last_row_pts = best_pts;
      }
    } catch (const FormatError&) {
      positioned = false;
      throw;
    }
  }
};

VideoDecoder::VideoDecoder(const std::filesystem::path& path, const VideoDecoderOptions& options)
    : impl_(std::make_unique<Impl>()) {
  impl_->open(path, options);
}
VideoDecoder::~VideoDecoder() = default;
VideoDecoder::VideoDecoder(VideoDecoder&&) noexcept = default;
VideoDecoder& VideoDecoder::operator=(VideoDecoder&&) noexcept = default;

const std::string& VideoDecoder::path() const { return impl_->path; }
const VideoStreamSummary& VideoDecoder::summary() const { return impl_->summary; }
const VideoDecoderStats& VideoDecoder::stats() const { return impl_->stats; }

Array VideoDecoder::decode_at(std::span<const double> timestamps_s) {
  Array out = Array::zeros(DType::kUInt8, {static_cast<int64_t>(timestamps_s.size()), impl_->summary.height,
                                           impl_->summary.width, 3});
  impl_->decode_into(timestamps_s, &out);
  return out;
}

void VideoDecoder::decode_into(std::span<const double> timestamps_s, Array* out) {
  impl_->decode_into(timestamps_s, out);
}

}  // namespace fluxvla::io
