// media_tool: drives fluxvla::io's media formats for the Python reference tests
// (tests/interop/test_{safetensors,npy,jpeg,video}.py). Arrays travel as .npy files, so every
// exchange also exercises our npy reader/writer against numpy.
//
//   media_tool write-safetensors OUT              deterministic tensors of all ten dtypes
//   media_tool write-npy DIR                      one .npy per supported dtype (+ 0-d, empty)
//   media_tool encode-jpeg IN.npy OUT.jpg QUALITY 444|422|420
//   media_tool decode-jpeg IN.jpg OUT.npy [lenient]
//   media_tool encode-video IN.npy OUT.mp4 av1|h264 FPS     prints the encoder name
//   media_tool decode-video IN.mp4 OUT.npy T1,T2,...  [TOLERANCE]
//   media_tool concat-video OUT.mp4 IN1.mp4 IN2.mp4 ...     prints segments as JSON
//   media_tool time-jpeg IN.npy QUALITY N          mean encode/decode microseconds (4:2:0) as JSON
// Exit status: 0 ok, 1 fluxvla::Error (message on stderr), 2 usage.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "fluxvla/core/error.h"
#include "fluxvla/core/timing.h"
#include "fluxvla/io/jpeg.h"
#include "fluxvla/io/npy.h"
#include "fluxvla/io/safetensors.h"
#include "fluxvla/io/video_concat.h"
#include "fluxvla/io/video_decoder.h"
#include "fluxvla/io/video_encoder.h"

namespace {

using namespace fluxvla;
using namespace fluxvla::io;

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError("cannot open '" + path + "'");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Element i of every test tensor: a formula the Python side recomputes.
NamedArrays reference_tensors() {
  NamedArrays t;
  std::vector<double> f64;
  std::vector<float> f32;
  std::vector<Float16> f16;
  std::vector<BFloat16> bf16;
  std::vector<int64_t> i64;
  std::vector<int32_t> i32;
  std::vector<int16_t> i16;
  std::vector<int8_t> i8;
  std::vector<uint8_t> u8;
  std::vector<bool> b;
  for (int i = 0; i < 24; ++i) {
    const double v = i * 0.5 - 3.0;
    f64.push_back(v / 3.0);
    f32.push_back(static_cast<float>(v / 3.0));
    f16.push_back(Float16::from_float(static_cast<float>(v)));
    bf16.push_back(BFloat16::from_float(static_cast<float>(v)));
    i64.push_back(static_cast<int64_t>(i) * 1000000007LL - 5);
    i32.push_back(i * 100003 - 7);
    i16.push_back(static_cast<int16_t>(i * 1000 - 12000));
    i8.push_back(static_cast<int8_t>(i * 10 - 120));
    u8.push_back(static_cast<uint8_t>(i * 10));
    b.push_back(i % 3 == 0);
  }
  t.emplace_back("f64", Array::from_vector(f64, {2, 3, 4}));
  t.emplace_back("f32", Array::from_vector(f32, {4, 6}));
  t.emplace_back("f16", Array::from_vector(f16, {24}));
  t.emplace_back("bf16", Array::from_vector(bf16, {6, 4}));
  t.emplace_back("i64", Array::from_vector(i64, {24}));
  t.emplace_back("i32", Array::from_vector(i32, {3, 8}));
  t.emplace_back("i16", Array::from_vector(i16, {24, 1}));
  t.emplace_back("i8", Array::from_vector(i8, {2, 12}));
  t.emplace_back("u8", Array::from_vector(u8, {24}));
  t.emplace_back("bool", Array::from_bools(b, {24}));
  t.emplace_back("scalar", Array::scalar<float>(2.5f));
  t.emplace_back("empty", Array::zeros(DType::kFloat32, {0, 3}));
  return t;
}

std::vector<double> parse_times(const std::string& text) {
  std::vector<double> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) out.push_back(std::stod(item));
  return out;
}

int run(const std::vector<std::string>& a) {
  if (a.empty()) return 2;
  const std::string& cmd = a[0];
  if (cmd == "write-safetensors" && a.size() == 2) {
    write_safetensors(a[1], reference_tensors(), {{"format", "np"}, {"writer", "fluxvla"}});
  } else if (cmd == "write-npy" && a.size() == 2) {
    for (const auto& [name, array] : reference_tensors()) {
      if (array.dtype() == DType::kBFloat16) continue;  // no numpy dtype
      write_npy(a[1] + "/" + name + ".npy", array);
    }
  } else if (cmd == "encode-jpeg" && a.size() == 5) {
    const Array rgb = read_npy(a[1]);
    JpegEncodeOptions options;
    options.quality = std::stoi(a[3]);
    options.subsampling = a[4] == "444"   ? ChromaSubsampling::k444
                          : a[4] == "422" ? ChromaSubsampling::k422
                                          : ChromaSubsampling::k420;
    const std::string bytes = encode_jpeg(rgb, options);
    std::ofstream(a[2], std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  } else if (cmd == "decode-jpeg" && (a.size() == 3 || a.size() == 4)) {
    const std::string bytes = read_file(a[1]);
    JpegDecodeOptions options;
    options.strict = a.size() == 3;
    write_npy(a[2],
              decode_jpeg({reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size()}, options, a[1]));
  } else if (cmd == "encode-video" && a.size() == 5) {
    VideoEncoderOptions options;
    options.codec = a[3] == "h264" ? VideoCodec::kH264 : VideoCodec::kAv1;
    options.fps = std::stoi(a[4]);
    std::printf("%s\n", encode_video(a[2], read_npy(a[1]), options).c_str());
  } else if (cmd == "decode-video" && (a.size() == 4 || a.size() == 5)) {
    VideoDecoderOptions options;
    if (a.size() == 5) options.tolerance_s = std::stod(a[4]);
    VideoDecoder decoder(a[1], options);
    write_npy(a[2], decoder.decode_at(parse_times(a[3])));
  } else if (cmd == "concat-video" && a.size() >= 3) {
    std::vector<std::filesystem::path> inputs(a.begin() + 2, a.end());
    nlohmann::json out = nlohmann::json::array();
    for (const auto& s : concat_videos(inputs, a[1])) {
      out.push_back({{"source", s.source},
                     {"num_frames", s.num_frames},
                     {"offset_frames", s.offset_frames},
                     {"from_timestamp", s.from_timestamp_s},
                     {"to_timestamp", s.to_timestamp_s}});
    }
    std::printf("%s\n", out.dump().c_str());
  } else if (cmd == "time-jpeg" && a.size() == 4) {
    const Array rgb = read_npy(a[1]);
    const int n = std::max(1, std::stoi(a[3]));
    JpegEncoder encoder;
    JpegDecoder decoder;
    const JpegEncodeOptions options{.quality = std::stoi(a[2])};
    std::string bytes;
    Stopwatch watch;
    for (int i = 0; i < n; ++i) bytes = encoder.encode(rgb, options);
    const double encode_us = watch.elapsed_s() / n * 1e6;
    Array out = Array::zeros(DType::kUInt8, rgb.shape());
    const std::span<const uint8_t> view(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
    watch.restart();
    for (int i = 0; i < n; ++i) decoder.decode_into(view, &out);
    const double decode_us = watch.elapsed_s() / n * 1e6;
    std::printf("%s\n",
                nlohmann::json{{"encode_us", encode_us}, {"decode_us", decode_us}, {"bytes", bytes.size()}}
                    .dump()
                    .c_str());
  } else {
    return 2;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  try {
    const int rc = run(args);
    if (rc == 2)
      std::fprintf(stderr, "media_tool: bad usage (see the comment at the top of media_tool.cc)\n");
    return rc;
  } catch (const fluxvla::Error& e) {
    std::fprintf(stderr, "media_tool: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "media_tool: error: %s\n", e.what());
    return 1;
  }
}
