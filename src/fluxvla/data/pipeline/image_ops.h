// Image kernels of the sample pipeline, on uint8 RGB images in HWC layout ([H, W, 3] Arrays,
// or [T, H, W, 3] stacks processed frame by frame). No libtorch, no OpenCV.
//
// resize(): separable resampling in PIL's convention (Image.resize): output pixel i covers
// source coordinates [i*s, (i+1)*s) with s = in/out; its center (i + 0.5) s - 0.5 is filtered
// with a kernel widened by max(s, 1) when downscaling (antialiasing), weights normalized. An axis
// whose size does not change is not resampled.
//   bilinear (triangle, support 1): Pillow's 8-bit algorithm bit for bit: coefficients in fixed
//     point with 22 fractional bits, int32 sums, the horizontal pass rounded to uint8, then the
//     vertical pass, which is what Pillow <= 12's Image.resize(BILINEAR) does; Pillow 13
//     runs the vertical pass first when the height shrinks much more than the width
//     (python-pillow/Pillow#9549) and then differs by at most 1 level on some pixels.
//   area (box: the mean over the covered pixels): the same weights in float with a single rounding,
//     so integer factors give the exact block mean (OpenCV's INTER_AREA); within 1 level of
//     Pillow's BOX, which rounds its intermediate (on 1-40% of values, measured).
//   nearest: source index floor((i + 0.5) s) accumulated as Pillow does; identical to Pillow's NEAREST.
//   tests/interop/test_image_ops.py measures all of this.
// letterbox(): resize keeping the aspect ratio to fit inside [h, w] (scaled size rounded),
// centered (offset rounded down), padded with `fill`.
// adjust_*(): torchvision's formulas on [0, 255] doubles, clamped and rounded half up:
//   brightness f: x f; contrast f: (x - m) f + m, m = mean of the grayscale image
//   (0.299 R + 0.587 G + 0.114 B; torchvision uses 0.2989 R); saturation f: (x - g) f + g with g
//   the pixel's gray value; hue h in [-0.5, 0.5]: rotate the HSV hue by h turns (gray pixels
//   unchanged). Equal to numpy versions of these formulas within 1 level (float ties).
// rotate(): by `degrees` counter-clockwise about the image center ((W - 1) / 2, (H - 1) / 2 in
// pixel-center coordinates: the same point as Pillow's (W / 2, H / 2) in its edge coordinates),
// bilinear with neighbours outside the image read as `fill`, rounded; output pixels whose source
// point lies outside [-0.5, W - 0.5] x [-0.5, H - 0.5] are `fill`. Versus Pillow's
// Image.rotate(BILINEAR, fillcolor): within 1 level (we round, Pillow truncates: about half the
// values are 1 higher) wherever both bilinear neighbours are inside the image; in the one-pixel
// band along the rotated border Pillow replicates the edge pixel and cuts to fill at the edge, we
// blend with fill, so values there differ by up to |pixel - fill|.
// to_chw_float(): [.., H, W, 3] uint8 -> [.., 3, H, W] float32 with y = (x / 255 - mean) / std
// (evaluated as x * (1 / (255 std)) - mean / std in float32: within 4e-7 of the double formula).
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
