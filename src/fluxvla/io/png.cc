#include "fluxvla/io/png.h"

#include <fmt/format.h>
#include <png.h>

#include <cstring>
#include <vector>

#include "fluxvla/core/error.h"

namespace fluxvla::io {

Array decode_png(std::span<const uint8_t> data, const std::string& what) {
  png_image image;
  std::memset(&image, 0, sizeof(image));
  image.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_memory(&image, data.data(), data.size())) {
    throw FormatError(fmt::format("{}: not a readable PNG: {}", what, image.message));
  }
  image.format = PNG_FORMAT_RGB;
  if (image.width == 0 || image.height == 0 ||
      static_cast<uint64_t>(image.width) * image.height > (uint64_t{1} << 28)) {
    png_image_free(&image);
    throw FormatError(fmt::format("{}: implausible PNG size {}x{}", what, image.width, image.height));
  }
  Array out =
      Array::zeros(DType::kUInt8, {static_cast<int64_t>(image.height), static_cast<int64_t>(image.width), 3});
  png_color black{0, 0, 0};
  if (!png_image_finish_read(&image, &black, out.raw_mutable(), 0, nullptr)) {
    const std::string message = image.message;
    png_image_free(&image);
    throw FormatError(fmt::format("{}: corrupt PNG: {}", what, message));
  }
  return out;
}

std::string encode_png(const Array& rgb) {
  if (rgb.dtype() != DType::kUInt8 || rgb.ndim() != 3 || rgb.dim(2) != 3) {
    throw InvalidArgument(fmt::format("encode_png: expected uint8 [H, W, 3], got {}", rgb.describe()));
  }
  png_image image;
  std::memset(&image, 0, sizeof(image));
  image.version = PNG_IMAGE_VERSION;
  image.width = static_cast<png_uint_32>(rgb.dim(1));
  image.height = static_cast<png_uint_32>(rgb.dim(0));
  image.format = PNG_FORMAT_RGB;
  png_alloc_size_t size = 0;
  if (!png_image_write_to_memory(&image, nullptr, &size, 0, rgb.raw(), 0, nullptr)) {
    throw Error(fmt::format("encode_png: {}", image.message));
  }
  std::string out(size, '\0');
  if (!png_image_write_to_memory(&image, out.data(), &size, 0, rgb.raw(), 0, nullptr)) {
    throw Error(fmt::format("encode_png: {}", image.message));
  }
  out.resize(size);
  return out;
}

}  // namespace fluxvla::io
