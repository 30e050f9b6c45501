#include "fluxvla/io/jpeg.h"

#include <turbojpeg.h>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"

namespace fluxvla::io {
namespace {

int to_tj(ChromaSubsampling s) {
  switch (s) {
    case ChromaSubsampling::k444: return TJSAMP_444;
    case ChromaSubsampling::k422: return TJSAMP_422;
    case ChromaSubsampling::k420: return TJSAMP_420;
    default: break;
  }
  throw InvalidArgument(
      fmt::format("jpeg encode: subsampling {} is not supported for RGB (use 444, 422 or 420)",
                  chroma_subsampling_name(s)));
}

ChromaSubsampling from_tj(int s) {
  switch (s) {
    case TJSAMP_444: return ChromaSubsampling::k444;
    case TJSAMP_422: return ChromaSubsampling::k422;
    case TJSAMP_420: return ChromaSubsampling::k420;
    case TJSAMP_GRAY: return ChromaSubsampling::kGray;
    case TJSAMP_440: return ChromaSubsampling::k440;
    case TJSAMP_411: return ChromaSubsampling::k411;
    default: return ChromaSubsampling::k420;
  }
}

std::string colorspace_name(int cs) {
  switch (cs) {
    case TJCS_RGB: return "RGB";
    case TJCS_YCbCr: return "YCbCr";
    case TJCS_GRAY: return "gray";
    case TJCS_CMYK: return "CMYK";
    case TJCS_YCCK: return "YCCK";
    default: return "unknown";
  }
}

// libturbojpeg takes non-const input pointers in 2.1 but does not write through them.
unsigned char* mutable_input(std::span<const uint8_t> data) {
  return const_cast<unsigned char*>(data.data());
}

}  // namespace

std::string_view chroma_subsampling_name(ChromaSubsampling subsampling) {
  switch (subsampling) {
    case ChromaSubsampling::k444: return "444";
    case ChromaSubsampling::k422: return "422";
    case ChromaSubsampling::k420: return "420";
    case ChromaSubsampling::kGray: return "gray";
    case ChromaSubsampling::k440: return "440";
    case ChromaSubsampling::k411: return "411";
  }
  return "unknown";
}

JpegEncoder::JpegEncoder() : handle_(tjInitCompress()) {
  if (handle_ == nullptr) throw Error(fmt::format("tjInitCompress failed: {}", tjGetErrorStr2(nullptr)));
}
JpegEncoder::~JpegEncoder() { tjDestroy(static_cast<tjhandle>(handle_)); }

std::string JpegEncoder::encode(const Array& rgb, const JpegEncodeOptions& options) {
  if (rgb.dtype() != DType::kUInt8 || rgb.ndim() != 3 || rgb.dim(2) != 3 || rgb.dim(0) <= 0 ||
      rgb.dim(1) <= 0) {
    throw InvalidArgument(fmt::format("jpeg encode: expected uint8 [H, W, 3] RGB, got {}", rgb.describe()));
  }
  if (options.quality < 1 || options.quality > 100) {
    throw InvalidArgument(fmt::format("jpeg encode: quality = {}: must be in 1..100", options.quality));
  }
  if (rgb.dim(0) > 65535 || rgb.dim(1) > 65535) {
    throw InvalidArgument(fmt::format("jpeg encode: {} exceeds JPEG's 65535-pixel limit", rgb.describe()));
  }
  const int subsamp = to_tj(options.subsampling);
  const int width = static_cast<int>(rgb.dim(1));
  const int height = static_cast<int>(rgb.dim(0));
  unsigned char* buffer = nullptr;
  unsigned long size = 0;
  const int rc = tjCompress2(static_cast<tjhandle>(handle_), static_cast<const unsigned char*>(rgb.raw()),
                             width, 0, height, TJPF_RGB, &buffer, &size, subsamp, options.quality, 0);
  if (rc != 0) {
    tjFree(buffer);
    throw Error(fmt::format("jpeg encode of {} failed: {}", rgb.describe(),
                            tjGetErrorStr2(static_cast<tjhandle>(handle_))));
  }
  std::string out(reinterpret_cast<const char*>(buffer), size);
  tjFree(buffer);
  return out;
}

JpegDecoder::JpegDecoder() : handle_(tjInitDecompress()) {
  if (handle_ == nullptr) throw Error(fmt::format("tjInitDecompress failed: {}", tjGetErrorStr2(nullptr)));
}
JpegDecoder::~JpegDecoder() { tjDestroy(static_cast<tjhandle>(handle_)); }

JpegInfo JpegDecoder::read_info(std::span<const uint8_t> data, const std::string& what) {
  if (data.size() < 4)
    throw FormatError(fmt::format("{}: {} bytes is too short for a JPEG", what, data.size()));
  int width = 0, height = 0, subsamp = 0, colorspace = 0;
  if (tjDecompressHeader3(static_cast<tjhandle>(handle_), mutable_input(data), data.size(), &width, &height,
                          &subsamp, &colorspace) != 0) {
    throw FormatError(fmt::format("{}: not a readable JPEG header: {}", what,
                                  tjGetErrorStr2(static_cast<tjhandle>(handle_))));
  }
  JpegInfo info;
  info.width = width;
  info.height = height;
  info.subsampling = from_tj(subsamp);
  info.colorspace = colorspace_name(colorspace);
  return info;
}

Array JpegDecoder::decode(std::span<const uint8_t> data, const JpegDecodeOptions& options,
                          const std::string& what) {
  const JpegInfo info = read_info(data, what);
  if (static_cast<int64_t>(info.width) * info.height > options.max_pixels) {
    throw FormatError(fmt::format("{}: {}x{} JPEG exceeds max_pixels = {}", what, info.width, info.height,
                                  options.max_pixels));
  }
  Array out = Array::zeros(DType::kUInt8, {info.height, info.width, 3});
  decode_into(data, &out, options, what);
  return out;
}

void JpegDecoder::decode_into(std::span<const uint8_t> data, Array* out, const JpegDecodeOptions& options,
                              const std::string& what) {
  const JpegInfo info = read_info(data, what);
  if (info.colorspace == "CMYK" || info.colorspace == "YCCK") {
    throw FormatError(
        fmt::format("{}: {} JPEGs are not supported (RGB, YCbCr and gray are)", what, info.colorspace));
  }
  if (out == nullptr || out->dtype() != DType::kUInt8 || out->ndim() != 3 || out->dim(0) != info.height ||
      out->dim(1) != info.width || out->dim(2) != 3) {
    throw InvalidArgument(fmt::format("{}: decode_into needs uint8 [{}, {}, 3], got {}", what, info.height,
                                      info.width, out ? out->describe() : "null"));
  }
  int flags = TJFLAG_LIMITSCANS;
  if (options.strict) flags |= TJFLAG_STOPONWARNING;
  const auto handle = static_cast<tjhandle>(handle_);
  const int rc =
      tjDecompress2(handle, mutable_input(data), data.size(), static_cast<unsigned char*>(out->raw_mutable()),
                    info.width, 0, info.height, TJPF_RGB, flags);
  if (rc != 0) {
    const bool warning = tjGetErrorCode(handle) == TJERR_WARNING;
    const std::string message = tjGetErrorStr2(handle);
    if (warning && !options.strict) {
      log_warn("{}: JPEG decoded with a warning: {}", what, message);
      return;
    }
    throw FormatError(fmt::format("{}: corrupt JPEG ({}): {}", what,
                                  warning ? "warning treated as error" : "error", message));
  }
}

std::string encode_jpeg(const Array& rgb, const JpegEncodeOptions& options) {
  return JpegEncoder().encode(rgb, options);
}

Array decode_jpeg(std::span<const uint8_t> data, const JpegDecodeOptions& options, const std::string& what) {
  return JpegDecoder().decode(data, options, what);
}

JpegInfo read_jpeg_info(std::span<const uint8_t> data, const std::string& what) {
  return JpegDecoder().read_info(data, what);
}

}  // namespace fluxvla::io
