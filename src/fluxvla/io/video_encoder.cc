#include "fluxvla/io/video_encoder.h"

#include <cstdlib>
#include <cstring>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/io/ffmpeg_support.h"

namespace fluxvla::io {

using namespace internal;

struct VideoEncoder::Impl {
  std::filesystem::path final_path;
  std::filesystem::path temp_path;
  int width = 0;
  int height = 0;
  VideoEncoderOptions options;
  std::string encoder_name;
  OutputFormatPtr format;
  CodecContextPtr codec;
  AVStream* stream = nullptr;
  SwsPtr sws;
  FramePtr frame = make_frame();
  PacketPtr packet = make_packet();
  int64_t next_pts = 0;
  bool header_written = false;
  bool finished = false;

  ~Impl() {
    if (!finished) {
      if (codec && avcodec_is_open(codec.get()) && avcodec_send_frame(codec.get(), nullptr) >= 0) {
        while (avcodec_receive_packet(codec.get(), packet.get()) >= 0) av_packet_unref(packet.get());
      }
      format.reset();  // closes the file before removing it
      std::error_code ec;
      std::filesystem::remove(temp_path, ec);
    }
  }

  const AVCodec* choose_encoder() {
    std::vector<const char*> names;
    if (options.codec == VideoCodec::kAv1) {
      if (width >= 64 && height >= 64) names.push_back("libsvtav1");
      names.push_back("libaom-av1");
      if (width >= 64 && height >= 64) names.push_back("librav1e");
    } else {
      names.push_back("libx264");
    }
    for (const char* name : names) {
      if (const AVCodec* c = avcodec_find_encoder_by_name(name)) return c;
    }
    throw InvalidArgument(fmt::format("video encode: no {} encoder for {}x{} in this FFmpeg build (tried {})",
                                      options.codec == VideoCodec::kAv1 ? "AV1" : "H.264", width, height,
                                      fmt::join(names, ", ")));
  }

  void open() {
    if (width <= 0 || height <= 0 || width % 2 != 0 || height % 2 != 0) {
      throw InvalidArgument(fmt::format(
          "video encode: {}x{}: width and height must be positive and even (yuv420p)", width, height));
    }
    if (options.fps <= 0 || options.fps > 1000) {
      throw InvalidArgument(fmt::format("VideoEncoderOptions.fps = {}: must be in 1..1000", options.fps));
    }
    if (options.gop < 1)
      throw InvalidArgument(fmt::format("VideoEncoderOptions.gop = {}: must be >= 1", options.gop));
    if (options.crf < 0 || options.crf > 63) {
      throw InvalidArgument(fmt::format("VideoEncoderOptions.crf = {}: must be in 0..63", options.crf));
    }
    quiet_ffmpeg_logs();
    setenv("SVT_LOG", "1", 0);
    const AVCodec* encoder = choose_encoder();
    encoder_name = encoder->name;
    temp_path = temp_path_for(final_path);
    temp_path += ".mp4";  // the muxer guesses nothing from it, but tools looking at leftovers do

    AVFormatContext* raw = nullptr;
    int rc = avformat_alloc_output_context2(&raw, nullptr, "mp4", temp_path.c_str());
    if (rc < 0 || raw == nullptr)
      throw Error(fmt::format("cannot create an mp4 muxer: {}", av_error_text(rc)));
    format.reset(raw);
    stream = avformat_new_stream(format.get(), nullptr);
    if (stream == nullptr) throw Error("out of memory: avformat_new_stream");
    codec.reset(avcodec_alloc_context3(encoder));
    if (!codec) throw Error("out of memory: avcodec_alloc_context3");
    codec->width = width;
    codec->height = height;
    codec->pix_fmt = AV_PIX_FMT_YUV420P;
    codec->time_base = AVRational{1, options.fps};
    codec->framerate = AVRational{options.fps, 1};
    codec->gop_size = options.gop;
    codec->thread_count = options.num_threads;
    if (format->oformat->flags & AVFMT_GLOBALHEADER) codec->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    AVDictionary* opts = nullptr;
    av_dict_set(&opts, "crf", std::to_string(options.crf).c_str(), 0);
    if (encoder_name == "libaom-av1") {
      codec->bit_rate = 0;  // constant quality
      av_dict_set(&opts, "cpu-used", options.preset.value_or("8").c_str(), 0);
      av_dict_set(&opts, "row-mt", "1", 0);
    } else if (options.preset) {
      av_dict_set(&opts, encoder_name == "librav1e" ? "speed" : "preset", options.preset->c_str(), 0);
    }
    rc = avcodec_open2(codec.get(), encoder, &opts);
    av_dict_free(&opts);
    if (rc < 0) {
      throw Error(fmt::format("video encode: cannot open {} for {}x{}: {}", encoder_name, width, height,
                              av_error_text(rc)));
    }
    rc = avcodec_parameters_from_context(stream->codecpar, codec.get());
    if (rc < 0) throw Error(fmt::format("video encode: codec parameters: {}", av_error_text(rc)));
    stream->time_base = codec->time_base;
    stream->avg_frame_rate = codec->framerate;
    rc = avio_open(&format->pb, temp_path.c_str(), AVIO_FLAG_WRITE);
    if (rc < 0) throw IoError(fmt::format("cannot create '{}': {}", temp_path.string(), av_error_text(rc)));
    rc = avformat_write_header(format.get(), nullptr);
    if (rc < 0)
      throw Error(fmt::format("video encode: writing the mp4 header failed: {}", av_error_text(rc)));
    header_written = true;

    frame->format = AV_PIX_FMT_YUV420P;
    frame->width = width;
    frame->height = height;
    rc = av_frame_get_buffer(frame.get(), 0);
    if (rc < 0) throw Error(fmt::format("video encode: frame buffer: {}", av_error_text(rc)));
    sws.reset(sws_getContext(width, height, AV_PIX_FMT_RGB24, width, height, AV_PIX_FMT_YUV420P, SWS_BILINEAR,
                             nullptr, nullptr, nullptr));
    if (!sws) throw Error("video encode: cannot create the RGB -> YUV converter");
  }

  void drain() {
    while (true) {
      int rc = avcodec_receive_packet(codec.get(), packet.get());
      if (rc == AVERROR(EAGAIN) || rc == AVERROR_EOF) return;
      if (rc < 0) throw Error(fmt::format("video encode: {} failed: {}", encoder_name, av_error_text(rc)));
      if (packet->duration == 0) packet->duration = 1;  // in codec time base: one frame
      av_packet_rescale_ts(packet.get(), codec->time_base, stream->time_base);
      packet->stream_index = stream->index;
      rc = av_interleaved_write_frame(format.get(), packet.get());
      if (rc < 0)
        throw IoError(fmt::format("writing '{}' failed: {}", temp_path.string(), av_error_text(rc)));
    }
  }

  void add(const uint8_t* rgb) {
    if (finished) throw InvalidArgument("video encode: add_frame after finish()");
    int rc = av_frame_make_writable(frame.get());
    if (rc < 0) throw Error(fmt::format("video encode: frame buffer: {}", av_error_text(rc)));
    const uint8_t* src[4] = {rgb, nullptr, nullptr, nullptr};
    const int src_stride[4] = {width * 3, 0, 0, 0};
    sws_scale(sws.get(), src, src_stride, 0, height, frame->data, frame->linesize);
    frame->pts = next_pts++;
    rc = avcodec_send_frame(codec.get(), frame.get());
    if (rc < 0)
      throw Error(
          fmt::format("video encode: {} rejected frame {}: {}", encoder_name, frame->pts, av_error_text(rc)));
    drain();
  }

  void finish() {
    if (finished) throw InvalidArgument("video encode: finish() called twice");
    int rc = avcodec_send_frame(codec.get(), nullptr);
    if (rc < 0 && rc != AVERROR_EOF)
      throw Error(fmt::format("video encode: flush failed: {}", av_error_text(rc)));
    drain();
    rc = av_write_trailer(format.get());
    if (rc < 0) throw IoError(fmt::format("writing '{}' failed: {}", temp_path.string(), av_error_text(rc)));
    avio_closep(&format->pb);
    publish_file_atomically(temp_path, final_path);
    finished = true;
  }
};

VideoEncoder::VideoEncoder(const std::filesystem::path& path, int width, int height,
                           const VideoEncoderOptions& options)
    : impl_(std::make_unique<Impl>()) {
  impl_->final_path = path;
  impl_->width = width;
  impl_->height = height;
  impl_->options = options;
  impl_->open();
}

VideoEncoder::~VideoEncoder() = default;

void VideoEncoder::add_frame(const Array& rgb) {
  if (rgb.dtype() != DType::kUInt8 || rgb.ndim() != 3 || rgb.dim(0) != impl_->height ||
      rgb.dim(1) != impl_->width || rgb.dim(2) != 3) {
    throw InvalidArgument(fmt::format("video encode: expected uint8 [{}, {}, 3], got {}", impl_->height,
                                      impl_->width, rgb.describe()));
  }
  impl_->add(static_cast<const uint8_t*>(rgb.raw()));
}

void VideoEncoder::add_frames(const Array& rgb) {
  if (rgb.dtype() != DType::kUInt8 || rgb.ndim() != 4 || rgb.dim(1) != impl_->height ||
      rgb.dim(2) != impl_->width || rgb.dim(3) != 3) {
    throw InvalidArgument(fmt::format("video encode: expected uint8 [N, {}, {}, 3], got {}", impl_->height,
                                      impl_->width, rgb.describe()));
  }
  const auto* p = static_cast<const uint8_t*>(rgb.raw());
  const size_t frame_bytes = static_cast<size_t>(impl_->width) * impl_->height * 3;
  for (int64_t i = 0; i < rgb.dim(0); ++i) impl_->add(p + i * frame_bytes);
}

void VideoEncoder::finish() { impl_->finish(); }
const std::string& VideoEncoder::encoder_name() const { return impl_->encoder_name; }
int64_t VideoEncoder::num_frames() const { return impl_->next_pts; }

std::string encode_video(const std::filesystem::path& path, const Array& frames,
                         const VideoEncoderOptions& options) {
  if (frames.dtype() != DType::kUInt8 || frames.ndim() != 4 || frames.dim(3) != 3) {
    throw InvalidArgument(
        fmt::format("encode_video: expected uint8 [N, H, W, 3], got {}", frames.describe()));
  }
  VideoEncoder encoder(path, static_cast<int>(frames.dim(2)), static_cast<int>(frames.dim(1)), options);
  encoder.add_frames(frames);
  encoder.finish();
  return encoder.encoder_name();
}

}  // namespace fluxvla::io
