// Image kernels of the sample pipeline, on uint8 RGB images in HWC layout ([H, W, 3] Arrays,
// or [T, H, W, 3] stacks processed frame by frame). No libtorch, no OpenCV.
//
// resize(): separable resampling in PIL's convention (Image.resize): output pixel i covers
// source coordinates [i*s, (i+1)*s) with s = in/out; its center (i + 0.5) s - 0.5 is filtered
// with a kernel widened by max(s, 1) when downscaling (antialiasing), weights normalized.
// Filters: bilinear (triangle, support 1), area (box: the mean over the covered pixels,
// PIL's BOX / OpenCV's INTER_AREA for integer factors), nearest. Horizontal pass first into a
// float buffer, then vertical, rounded once (PIL rounds the intermediate to uint8, so results
// differ from PIL by at most 1 level; tests/interop/test_image_ops.py measures it).
// letterbox(): resize keeping the aspect ratio to fit inside [h, w], centered, padded with `fill`.
// adjust_*(): torchvision's formulas on [0, 255] floats, clamped and rounded:
//   brightness f: x f; contrast f: (x - m) f + m, m = mean of the grayscale image
//   (0.299 R + 0.587 G + 0.114 B); saturation f: (x - g) f + g with g the pixel's gray value;
//   hue h in [-0.5, 0.5]: rotate the HSV hue by h turns.
// rotate(): by `degrees` counter-clockwise about the image center, bilinear, `fill` outside.
// to_chw_float(): [.., H, W, 3] uint8 -> [.., 3, H, W] float32 with y = (x / 255 - mean) / std.
#pragma once

#include <array>
#include <cstdint>

#include "fluxvla/core/array.h"

namespace fluxvla::data::image {

enum class Filter { kBilinear, kArea, kNearest };

Array resize(const Array& images, int64_t height, int64_t width, Filter filter);
Array letterbox(const Array& images, int64_t height, int64_t width, Filter filter, uint8_t fill);
Array crop(const Array& images, int64_t top, int64_t left, int64_t height, int64_t width);
void adjust_brightness(Array& images, double factor);
void adjust_contrast(Array& images, double factor);
void adjust_saturation(Array& images, double factor);
void adjust_hue(Array& images, double shift);
Array rotate(const Array& images, double degrees, uint8_t fill);
Array to_chw_float(const Array& images, const std::array<float, 3>& mean, const std::array<float, 3>& std);

// Throws InvalidArgument naming `what` unless `images` is uint8 [H, W, 3] or [T, H, W, 3].
void check_hwc(const Array& images, const std::string& what);

}  // namespace fluxvla::data::image
