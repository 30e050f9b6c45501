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

tjhandle new_decompressor() {
  const tjhandle handle = tjInitDecompress();
  if (handle == nullptr) throw Error(fmt::format("tjInitDecompress failed: {}", tjGetErrorStr2(nullptr)));
  return handle;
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

// Two defects of libturbojpeg 2.1 (2.1.5, as Debian 12 ships it: read in its turbojpeg.c and
// reproduced with it) shape the decoder:
//
// 1. tjDecompressHeader3's error handler returns without jpeg_abort_decompress(): after a failed
//    header read the handle stays mid-header (DSTATE_INHEADER, with the marker reader inside the
//    segment that failed), and the next tjDecompressHeader3 / tjDecompress2 resumes that parse on
//    the new data instead of starting over. A "Bogus DQT index 15" then repeats on every later
//    input, valid ones included (the new data's SOI bytes are read as the rest of the old DQT).
//    libturbojpeg has no call to reset a handle, so a failure replaces it (reset_handle(): ~0.2 us,
//    measured as tjInitDecompress + tjDestroy, on the failure path only). We replace it on every
//    throw, not only after a failed header read, so a rejected input also leaves none of its tables
//    behind (a header read that succeeds has already loaded them).
// 2. tjGetErrorCode() says TJERR_WARNING whenever a warning was emitted during the call, even
//    when a fatal error followed it and ended the decode (my_error_exit leaves the warning flag
//    set). A lenient caller trusting it returns an image that was never (fully) decoded: for a
//    progressive or multi-scan file libjpeg reads every scan before writing a row, so a warning in
//    one scan followed by an error in a later one leaves the whole output untouched (zeros, or the
//    previous frame in decode_into). The same happens for a datastream without an image: a marker
//    length past the end makes libjpeg warn "Premature end of JPEG file", insert a fake EOI and
//    then fail "JPEG datastream contains no image". decode_into() tells the cases apart: see there.
//    (tjDecompressHeader3 itself returns success, with the size unset, for a datastream that ends
//    before any image: read_info() checks the size.)
JpegDecoder::JpegDecoder() : handle_(new_decompressor()) {}
JpegDecoder::~JpegDecoder() {
  if (handle_ != nullptr) tjDestroy(static_cast<tjhandle>(handle_));
}

void* JpegDecoder::handle() {
  if (handle_ == nullptr) handle_ = new_decompressor();
  return handle_;
}

void JpegDecoder::reset_handle() noexcept {
  if (handle_ != nullptr) tjDestroy(static_cast<tjhandle>(handle_));
  handle_ = tjInitDecompress();  // nullptr when out of memory: handle() tries again (and throws)
}

JpegInfo JpegDecoder::read_info(std::span<const uint8_t> data, const std::string& what) {
  if (data.size() < 4) {
    reset_handle();  // every throw leaves the decoder as if new (jpeg.h)
    throw FormatError(fmt::format("{}: {} bytes is too short for a JPEG", what, data.size()));
  }
  const auto h = static_cast<tjhandle>(handle());
  int width = 0, height = 0, subsamp = 0, colorspace = 0;
  const int rc =
      tjDecompressHeader3(h, mutable_input(data), data.size(), &width, &height, &subsamp, &colorspace);
  if (rc != 0 || width < 1 || height < 1) {
    // rc == 0 without a size: the datastream ended (a real or, after a warning, a fake EOI) before
    // a frame header; libjpeg took it for a tables-only datastream.
    const bool warning = tjGetErrorCode(h) == TJERR_WARNING;
    const std::string message = (rc != 0 || warning) ? tjGetErrorStr2(h) : "only tables";
    reset_handle();  // defect 1 above
    if (rc != 0) throw FormatError(fmt::format("{}: not a readable JPEG header: {}", what, message));
    throw FormatError(
        fmt::format("{}: not a readable JPEG header: JPEG datastream contains no image ({})", what, message));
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
    reset_handle();  // drops the tables read_info loaded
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
    reset_handle();  // drops the tables read_info loaded
    throw FormatError(
        fmt::format("{}: {} JPEGs are not supported (RGB, YCbCr and gray are)", what, info.colorspace));
  }
  if (out == nullptr || out->dtype() != DType::kUInt8 || out->ndim() != 3 || out->dim(0) != info.height ||
      out->dim(1) != info.width || out->dim(2) != 3) {
    reset_handle();
    throw InvalidArgument(fmt::format("{}: decode_into needs uint8 [{}, {}, 3], got {}", what, info.height,
                                      info.width, out ? out->describe() : "null"));
  }
  const auto h = static_cast<tjhandle>(handle());
  // tjDecompress2 scales to fit width x height; given the header's size it decodes at 1/1, so a
  // successful call has written every row of `out`.
  const auto run = [&](int flags) {
    return tjDecompress2(h, mutable_input(data), data.size(), static_cast<unsigned char*>(out->raw_mutable()),
                         info.width, 0, info.height, TJPF_RGB, flags);
  };
  // First pass, in both modes, stops at the first warning: then TJERR_WARNING is exact (the
  // warning ends the call before anything else can fail) and the message is that warning's.
  if (run(TJFLAG_LIMITSCANS | TJFLAG_STOPONWARNING) == 0) return;
  const bool warning = tjGetErrorCode(h) == TJERR_WARNING;
  const std::string first = tjGetErrorStr2(h);
  if (!warning || options.strict) {
    reset_handle();
    throw FormatError(fmt::format("{}: corrupt JPEG ({}): {}", what,
                                  warning ? "warning treated as error" : "error", first));
  }
  // Lenient, and the file has warnings: decode it to the end. The call fails either way (-1 and
  // TJERR_WARNING, defect 2 above); what differs is the message. libjpeg formats only the first
  // warning of a datastream into it (jerror.c's emit_message at trace_level 0) but every fatal
  // error, so the message is still `first` exactly when no error followed.
  if (run(TJFLAG_LIMITSCANS) == 0) return;  // not expected: the first pass's warning recurs
  const std::string last = tjGetErrorStr2(h);
  if (tjGetErrorCode(h) == TJERR_WARNING && last == first) {
    log_warn("{}: JPEG decoded with a warning: {}", what, first);
    return;
  }
  reset_handle();
  throw FormatError(fmt::format("{}: corrupt JPEG (error after the warning \"{}\"): {}", what, first, last));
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
