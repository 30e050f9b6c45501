// JPEG encode/decode of RGB images through libturbojpeg (libjpeg-turbo 2.1).
//
// Images are uint8 [H, W, 3] RGB, C-contiguous (row-major, channels last).
// Encoding: quality 1..100 and chroma subsampling 4:4:4 / 4:2:2 / 4:2:0 (the default, as
// Pillow and the original FluxVLA serving path use). Decoding accepts any baseline or
// progressive JPEG (grayscale and YCbCr are converted to RGB; CMYK is refused) with the accurate
// integer IDCT and smooth ("fancy") upsampling — the defaults of Pillow, so both decode the same
// file to the same pixels within 1 level (tests/interop/test_jpeg.py).
//
// Corrupt data: libjpeg distinguishes errors (cannot decode) from warnings (decoded something,
// e.g. a truncated file whose missing rows are filled grey, or extraneous bytes). Errors always
// throw FormatError naming the input and libjpeg's message, an error that follows a warning in the
// same file included (libturbojpeg 2.1 reports those as warnings; jpeg.cc tells them apart), and so
// does a datastream without an image (tables only, or a marker segment running past the end of the
// data). Warnings throw too when JpegDecodeOptions::strict (the default); with strict = false they
// are logged once per call (log_warn) and the image is returned. Progressive files with more than
// 500 scans are refused (TJFLAG_LIMITSCANS, a denial-of-service guard), and so are images above
// max_pixels.
//
// JpegEncoder / JpegDecoder keep one libturbojpeg handle each and reuse it across calls; they
// are not thread-safe (one per thread). The free functions make a temporary one per call.
// State a JpegDecoder call leaves behind:
// - a call that throws leaves the decoder as if new: its handle is replaced (libturbojpeg 2.1
//   leaves a handle mid-parse after a failed header read, and reusing it fails every later call);
// - a call that returns leaves the quantization and Huffman tables of the JPEG it read in the
//   handle (libjpeg's support for abbreviated datastreams): a later JPEG without tables of its own
//   decodes with them, where a new decoder throws "Quantization table 0x00 was not defined".
// A replacement handle costs ~0.2 us (tjInitDecompress + tjDestroy, measured), on failures only.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>

#include "fluxvla/core/array.h"

namespace fluxvla::io {

enum class ChromaSubsampling { k444, k422, k420, kGray, k440, k411 };
// "444", "422", "420", "gray", "440", "411"
std::string_view chroma_subsampling_name(ChromaSubsampling subsampling);

struct JpegEncodeOptions {
  int quality = 90;                                         // 1..100
  ChromaSubsampling subsampling = ChromaSubsampling::k420;  // k444, k422 or k420 for RGB input
};

struct JpegDecodeOptions {
  bool strict = true;                  // libjpeg warnings (truncation, junk) are errors
  int64_t max_pixels = 1'000'000'000;  // refuse larger images (width * height)
};

struct JpegInfo {
  int width = 0;
  int height = 0;
  ChromaSubsampling subsampling = ChromaSubsampling::k420;
  std::string colorspace;  // "YCbCr", "RGB", "gray", "CMYK", "YCCK"
};

class JpegEncoder {
 public:
  JpegEncoder();
  ~JpegEncoder();
  JpegEncoder(const JpegEncoder&) = delete;
  JpegEncoder& operator=(const JpegEncoder&) = delete;
  // Throws InvalidArgument for a non-uint8 [H, W, 3] image, a quality outside 1..100 or a
  // subsampling other than 444/422/420; Error if libturbojpeg fails.
  std::string encode(const Array& rgb, const JpegEncodeOptions& options = {});

 private:
  void* handle_ = nullptr;
};

class JpegDecoder {
 public:
  JpegDecoder();
  ~JpegDecoder();
  JpegDecoder(const JpegDecoder&) = delete;
  JpegDecoder& operator=(const JpegDecoder&) = delete;
  // `what` names the input in errors (a file path or "observation.images.top"). Throws
  // FormatError for a header libjpeg cannot read or one without an image (width or height 0).
  JpegInfo read_info(std::span<const uint8_t> data, const std::string& what = "<jpeg>");
  // uint8 [H, W, 3] of the header's size. Throws FormatError on corrupt data (see the file comment).
  Array decode(std::span<const uint8_t> data, const JpegDecodeOptions& options = {},
               const std::string& what = "<jpeg>");
  // Decodes into `out`, which must be a writable uint8 [H, W, 3] of the image's size (no output
  // allocation, for the serving path; libjpeg still allocates its working memory per call).
  // Throws InvalidArgument on a size mismatch (`out` untouched) and FormatError on corrupt data
  // (`out` then holds an unspecified, partly decoded image). In lenient mode a file with warnings
  // is decoded twice (the first pass stops at the first warning, see jpeg.cc).
  void decode_into(std::span<const uint8_t> data, Array* out, const JpegDecodeOptions& options = {},
                   const std::string& what = "<jpeg>");

 private:
  void* handle();                // the libturbojpeg handle, created again if a reset failed
  void reset_handle() noexcept;  // after a failure: replaces the handle (nullptr if out of memory)

  void* handle_ = nullptr;
};

std::string encode_jpeg(const Array& rgb, const JpegEncodeOptions& options = {});
Array decode_jpeg(std::span<const uint8_t> data, const JpegDecodeOptions& options = {},
                  const std::string& what = "<jpeg>");
JpegInfo read_jpeg_info(std::span<const uint8_t> data, const std::string& what = "<jpeg>");

}  // namespace fluxvla::io
