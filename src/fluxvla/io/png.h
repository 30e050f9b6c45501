// PNG encode / decode (libpng's simplified API), for image columns of LeRobot / HF datasets
// (struct {bytes, path} holding PNG files).
//
// decode_png: uint8 [H, W, 3] RGB (grey and palette images are expanded, alpha is dropped by
// compositing onto black, 16-bit samples are reduced to 8). encode_png: RGB uint8 [H, W, 3].
// Corrupt or truncated data -> FormatError naming `what` and libpng's message.
#pragma once

#include <cstdint>
#include <span>
#include <string>

#include "fluxvla/core/array.h"

namespace fluxvla::io {

Array decode_png(std::span<const uint8_t> data, const std::string& what = "<png>");
std::string encode_png(const Array& rgb);

}  // namespace fluxvla::io
