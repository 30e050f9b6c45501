#include "fluxvla/data/pipeline/image_ops.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::data::image {

namespace {

struct Geometry {
  int64_t frames, height, width;
};

Geometry geometry(const Array& a) {
  if (a.ndim() == 3) return {1, a.dim(0), a.dim(1)};
  return {a.dim(0), a.dim(1), a.dim(2)};
}

Shape with_size(const Array& like, int64_t h, int64_t w, int64_t c = 3) {
  if (like.ndim() == 3) return {h, w, c};
  return {like.dim(0), h, w, c};
}

inline uint8_t to_u8(double v) { return static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L)); }

// Sparse resampling matrix of one axis: for output i, weights over source [first, first + count).
// Computed exactly as PIL's precompute_coeffs (double arithmetic in the same order), so that the
// fixed-point coefficients below are bit-identical to PIL's.
struct AxisWeights {
  std::vector<int64_t> first;
  std::vector<int64_t> count;
  int64_t taps = 0;
  std::vector<double> weights;  // out x taps, normalized to sum 1
};

// PIL's filter functions (the box is half-open so adjacent pixels never both count fully).
double filter_value(Filter f, double x) {
  switch (f) {
    case Filter::kBilinear: return std::abs(x) < 1.0 ? 1.0 - std::abs(x) : 0.0;
    case Filter::kArea: return x > -0.5 && x <= 0.5 ? 1.0 : 0.0;
    case Filter::kNearest: break;
  }
  return 0.0;
}

AxisWeights axis_weights(int64_t in, int64_t out, Filter f) {
  AxisWeights w;
  const double scale = static_cast<double>(in) / static_cast<double>(out);
  const double widen = std::max(scale, 1.0);
  const double inv_widen = 1.0 / widen;  // PIL multiplies by the reciprocal; keep it bit-identical
  const double support = (f == Filter::kBilinear ? 1.0 : 0.5) * widen;
  w.taps = static_cast<int64_t>(std::ceil(support)) * 2 + 1;
  w.first.resize(out);
  w.count.resize(out);
  w.weights.assign(static_cast<size_t>(out * w.taps), 0.0);
  for (int64_t i = 0; i < out; ++i) {
    const double center = (static_cast<double>(i) + 0.5) * scale;
    const int64_t lo = std::max<int64_t>(0, static_cast<int64_t>(center - support + 0.5));
    const int64_t hi = std::min<int64_t>(in, static_cast<int64_t>(center + support + 0.5));
    double* k = w.weights.data() + i * w.taps;
    double total = 0;
    for (int64_t j = lo; j < hi; ++j) {
      k[j - lo] = filter_value(f, (static_cast<double>(j) - center + 0.5) * inv_widen);
      total += k[j - lo];
    }
    if (total != 0.0) {
      for (int64_t j = 0; j < hi - lo; ++j) k[j] /= total;
    }
    w.first[i] = lo;
    w.count[i] = hi - lo;
  }
  return w;
}

// PIL's 8-bit path: coefficients in fixed point with 22 fractional bits, accumulation in int32
// starting from one half (rounding), result shifted back and clamped; each pass rounds to uint8.
constexpr int kPrecisionBits = 22;

std::vector<int32_t> fixed_point(const AxisWeights& w) {
  std::vector<int32_t> k(w.weights.size());
  const double one = static_cast<double>(1 << kPrecisionBits);
  for (size_t i = 0; i < k.size(); ++i) {
    const double v = w.weights[i];
    k[i] = static_cast<int32_t>(v < 0 ? -0.5 + v * one : 0.5 + v * one);
  }
  return k;
}

inline uint8_t clip_fixed(int32_t acc) {
  return static_cast<uint8_t>(std::clamp<int32_t>(acc >> kPrecisionBits, 0, 255));  // arithmetic shift
}

// Bilinear: PIL's ImagingResample, bit for bit. Horizontal pass (only when the width changes)
// over the source rows the vertical pass reads, rounded to uint8; then the vertical pass.
void resize_frame_fixed(const uint8_t* src, int64_t ih, int64_t iw, uint8_t* dst, int64_t oh, int64_t ow,
                        const AxisWeights& wx, const std::vector<int32_t>& kx, const AxisWeights& wy,
                        const std::vector<int32_t>& ky, std::vector<uint8_t>& tmp) {
  constexpr int32_t kHalf = 1 << (kPrecisionBits - 1);
  const uint8_t* rows = src;  // rows [row0, row1) of a [.., ow, 3] image
  int64_t row0 = 0;
  if (ow != iw) {
    row0 = oh != ih ? wy.first.front() : 0;
    const int64_t row1 = oh != ih ? wy.first.back() + wy.count.back() : ih;
    tmp.resize(static_cast<size_t>((row1 - row0) * ow * 3));
    for (int64_t y = row0; y < row1; ++y) {
      const uint8_t* row = src + y * iw * 3;
      uint8_t* out = tmp.data() + (y - row0) * ow * 3;
      for (int64_t x = 0; x < ow; ++x) {
        const int32_t* k = kx.data() + x * wx.taps;
        const uint8_t* p = row + wx.first[x] * 3;
        int32_t r = kHalf, g = kHalf, b = kHalf;
        for (int64_t j = 0; j < wx.count[x]; ++j) {
          r += p[3 * j] * k[j];
          g += p[3 * j + 1] * k[j];
          b += p[3 * j + 2] * k[j];
        }
        out[3 * x] = clip_fixed(r);
        out[3 * x + 1] = clip_fixed(g);
        out[3 * x + 2] = clip_fixed(b);
      }
    }
    rows = tmp.data();
  }
  if (oh == ih) {
    std::memcpy(dst, rows, static_cast<size_t>(oh * ow * 3));
    return;
  }
  std::vector<int32_t> acc(static_cast<size_t>(ow * 3));
  for (int64_t y = 0; y < oh; ++y) {
    std::fill(acc.begin(), acc.end(), kHalf);
    const int32_t* k = ky.data() + y * wy.taps;
    for (int64_t j = 0; j < wy.count[y]; ++j) {
      const uint8_t* row = rows + (wy.first[y] + j - row0) * ow * 3;
      const int32_t kj = k[j];
      for (int64_t i = 0; i < ow * 3; ++i) acc[i] += row[i] * kj;
    }
    uint8_t* out = dst + y * ow * 3;
    for (int64_t i = 0; i < ow * 3; ++i) out[i] = clip_fixed(acc[i]);
  }
}

// Area: the same weights in float with one rounding at the end, so integer factors give the exact
// block mean (PIL's BOX rounds its horizontal intermediate too and can be 1 level off it).
void resize_frame_float(const uint8_t* src, int64_t ih, int64_t iw, uint8_t* dst, int64_t oh, int64_t ow,
                        const AxisWeights& wx, const std::vector<float>& kx, const AxisWeights& wy,
                        const std::vector<float>& ky, std::vector<float>& tmp) {
  tmp.assign(static_cast<size_t>(ih * ow * 3), 0.f);
  for (int64_t y = 0; y < ih; ++y) {
    const uint8_t* row = src + y * iw * 3;
    float* out = tmp.data() + y * ow * 3;
    for (int64_t x = 0; x < ow; ++x) {
      const float* w = kx.data() + x * wx.taps;
      const uint8_t* p = row + wx.first[x] * 3;
      float r = 0, g = 0, b = 0;
      for (int64_t k = 0; k < wx.count[x]; ++k) {
        r += w[k] * p[3 * k];
        g += w[k] * p[3 * k + 1];
        b += w[k] * p[3 * k + 2];
      }
      out[3 * x] = r;
      out[3 * x + 1] = g;
      out[3 * x + 2] = b;
    }
  }
  std::vector<float> acc(static_cast<size_t>(ow * 3));
  for (int64_t y = 0; y < oh; ++y) {
    std::fill(acc.begin(), acc.end(), 0.f);
    const float* w = ky.data() + y * wy.taps;
    for (int64_t k = 0; k < wy.count[y]; ++k) {
      const float* row = tmp.data() + (wy.first[y] + k) * ow * 3;
      const float wk = w[k];
      for (int64_t i = 0; i < ow * 3; ++i) acc[i] += wk * row[i];
    }
    uint8_t* out = dst + y * ow * 3;
    for (int64_t i = 0; i < ow * 3; ++i) out[i] = static_cast<uint8_t>(std::clamp(acc[i] + 0.5f, 0.f, 255.f));
  }
}

// Nearest: PIL's ImagingScaleAffine: source index floor(c) with c = s / 2 advanced by s = in / out
// per pixel (accumulated, as PIL does, so ties land on the same side).
std::vector<int64_t> nearest_index(int64_t in, int64_t out) {
  std::vector<int64_t> idx(static_cast<size_t>(out));
  const double step = static_cast<double>(in) / static_cast<double>(out);
  double c = step * 0.5;
  for (int64_t i = 0; i < out; ++i, c += step) idx[i] = std::min<int64_t>(static_cast<int64_t>(c), in - 1);
  return idx;
}

void resize_frame_nearest(const uint8_t* src, int64_t iw, uint8_t* dst, int64_t oh, int64_t ow,
                          const std::vector<int64_t>& xs, const std::vector<int64_t>& ys) {
  for (int64_t y = 0; y < oh; ++y) {
    const uint8_t* row = src + ys[y] * iw * 3;
    uint8_t* out = dst + y * ow * 3;
    for (int64_t x = 0; x < ow; ++x) std::memcpy(out + 3 * x, row + xs[x] * 3, 3);
  }
}

template <class Fn>
void for_each_pixel(Array& images, Fn fn) {
  uint8_t* p = static_cast<uint8_t*>(images.raw_mutable());
  const int64_t n = images.numel() / 3;
  for (int64_t i = 0; i < n; ++i, p += 3) fn(p);
}

}  // namespace

void check_hwc(const Array& images, const std::string& what) {
  const bool shape_ok = (images.ndim() == 3 || images.ndim() == 4) && images.dim(-1) == 3;
  if (images.dtype() != DType::kUInt8 || !shape_ok) {
    throw InvalidArgument(
        fmt::format("{}: expected uint8 images [H, W, 3] or [T, H, W, 3], got {}", what, images.describe()));
  }
}

Array resize(const Array& images, int64_t height, int64_t width, Filter filter) {
  check_hwc(images, "resize");
  if (height <= 0 || width <= 0)
    throw InvalidArgument(fmt::format("resize: bad size [{}, {}]", height, width));
  const Geometry g = geometry(images);
  if (g.height == height && g.width == width) return images;
  Array out = Array::uninitialized(DType::kUInt8, with_size(images, height, width));
  const auto* src = static_cast<const uint8_t*>(images.raw());
  auto* dst = static_cast<uint8_t*>(out.raw_mutable());
  const int64_t in_frame = g.height * g.width * 3, out_frame = height * width * 3;
  if (filter == Filter::kNearest) {
    const std::vector<int64_t> xs = nearest_index(g.width, width), ys = nearest_index(g.height, height);
    for (int64_t t = 0; t < g.frames; ++t)
      resize_frame_nearest(src + t * in_frame, g.width, dst + t * out_frame, height, width, xs, ys);
    return out;
  }
  const AxisWeights wx = axis_weights(g.width, width, filter);
  const AxisWeights wy = axis_weights(g.height, height, filter);
  if (filter == Filter::kBilinear) {
    const std::vector<int32_t> kx = fixed_point(wx), ky = fixed_point(wy);
    std::vector<uint8_t> tmp;
    for (int64_t t = 0; t < g.frames; ++t) {
      resize_frame_fixed(src + t * in_frame, g.height, g.width, dst + t * out_frame, height, width, wx, kx,
                         wy, ky, tmp);
    }
    return out;
  }
  const std::vector<float> kx(wx.weights.begin(), wx.weights.end()), ky(wy.weights.begin(), wy.weights.end());
  std::vector<float> tmp;
  for (int64_t t = 0; t < g.frames; ++t) {
    resize_frame_float(src + t * in_frame, g.height, g.width, dst + t * out_frame, height, width, wx, kx, wy,
                       ky, tmp);
  }
  return out;
}

Array letterbox(const Array& images, int64_t height, int64_t width, Filter filter, uint8_t fill) {
  check_hwc(images, "letterbox");
  const Geometry g = geometry(images);
  const double s = std::min(static_cast<double>(height) / g.height, static_cast<double>(width) / g.width);
  const int64_t rh = std::clamp<int64_t>(std::lround(g.height * s), 1, height);
  const int64_t rw = std::clamp<int64_t>(std::lround(g.width * s), 1, width);
  const Array scaled = resize(images, rh, rw, filter);
  Array out = Array::uninitialized(DType::kUInt8, with_size(images, height, width));
  std::memset(out.raw_mutable(), fill, out.nbytes());
  const int64_t top = (height - rh) / 2, left = (width - rw) / 2;
  const auto* src = static_cast<const uint8_t*>(scaled.raw());
  auto* dst = static_cast<uint8_t*>(out.raw_mutable());
  for (int64_t t = 0; t < g.frames; ++t) {
    for (int64_t y = 0; y < rh; ++y) {
      std::memcpy(dst + ((t * height + top + y) * width + left) * 3, src + ((t * rh + y) * rw) * 3,
                  static_cast<size_t>(rw * 3));
    }
  }
  return out;
}

Array crop(const Array& images, int64_t top, int64_t left, int64_t height, int64_t width) {
  check_hwc(images, "crop");
  const Geometry g = geometry(images);
  if (top < 0 || left < 0 || height <= 0 || width <= 0 || top + height > g.height || left + width > g.width) {
    throw InvalidArgument(
        fmt::format("crop: window top={} left={} size [{}, {}] outside an image of [{}, {}]", top, left,
                    height, width, g.height, g.width));
  }
  Array out = Array::uninitialized(DType::kUInt8, with_size(images, height, width));
  const auto* src = static_cast<const uint8_t*>(images.raw());
  auto* dst = static_cast<uint8_t*>(out.raw_mutable());
  for (int64_t t = 0; t < g.frames; ++t) {
    for (int64_t y = 0; y < height; ++y) {
      std::memcpy(dst + ((t * height + y) * width) * 3, src + ((t * g.height + top + y) * g.width + left) * 3,
                  static_cast<size_t>(width * 3));
    }
  }
  return out;
}

void adjust_brightness(Array& images, double factor) {
  check_hwc(images, "adjust_brightness");
  for_each_pixel(images, [&](uint8_t* p) {
    for (int c = 0; c < 3; ++c) p[c] = to_u8(p[c] * factor);
  });
}

void adjust_contrast(Array& images, double factor) {
  check_hwc(images, "adjust_contrast");
  const Geometry g = geometry(images);
  const int64_t pixels = g.height * g.width;
  auto* base = static_cast<uint8_t*>(images.raw_mutable());
  for (int64_t t = 0; t < g.frames; ++t) {
    uint8_t* img = base + t * pixels * 3;
    double sum = 0;
    for (int64_t i = 0; i < pixels; ++i)
      sum += 0.299 * img[3 * i] + 0.587 * img[3 * i + 1] + 0.114 * img[3 * i + 2];
    const double mean = sum / static_cast<double>(pixels);
    for (int64_t i = 0; i < pixels * 3; ++i) img[i] = to_u8((img[i] - mean) * factor + mean);
  }
}

void adjust_saturation(Array& images, double factor) {
  check_hwc(images, "adjust_saturation");
  for_each_pixel(images, [&](uint8_t* p) {
    const double gray = 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
    for (int c = 0; c < 3; ++c) p[c] = to_u8((p[c] - gray) * factor + gray);
  });
}

void adjust_hue(Array& images, double shift) {
  check_hwc(images, "adjust_hue");
  if (shift < -0.5 || shift > 0.5)
    throw InvalidArgument(fmt::format("adjust_hue: shift {} outside [-0.5, 0.5]", shift));
  for_each_pixel(images, [&](uint8_t* p) {
    const double r = p[0] / 255.0, g = p[1] / 255.0, b = p[2] / 255.0;
    const double mx = std::max({r, g, b}), mn = std::min({r, g, b}), d = mx - mn;
    if (d <= 0) return;  // gray: hue undefined, unchanged
    double h = mx == r ? (g - b) / d : (mx == g ? 2.0 + (b - r) / d : 4.0 + (r - g) / d);
    h = h / 6.0 + shift;
    h -= std::floor(h);
    const double s = d / mx, v = mx;
    const double hh = h * 6.0;
    const int sector = static_cast<int>(hh) % 6;
    const double f = hh - std::floor(hh);
    const double pp = v * (1 - s), q = v * (1 - s * f), tt = v * (1 - s * (1 - f));
    double rgb[3];
    switch (sector) {
      case 0: rgb[0] = v, rgb[1] = tt, rgb[2] = pp; break;
      case 1: rgb[0] = q, rgb[1] = v, rgb[2] = pp; break;
      case 2: rgb[0] = pp, rgb[1] = v, rgb[2] = tt; break;
      case 3: rgb[0] = pp, rgb[1] = q, rgb[2] = v; break;
      case 4: rgb[0] = tt, rgb[1] = pp, rgb[2] = v; break;
      default: rgb[0] = v, rgb[1] = pp, rgb[2] = q; break;
    }
    for (int c = 0; c < 3; ++c) p[c] = to_u8(rgb[c] * 255.0);
  });
}

Array rotate(const Array& images, double degrees, uint8_t fill) {
  check_hwc(images, "rotate");
  const Geometry g = geometry(images);
  Array out = Array::uninitialized(DType::kUInt8, images.shape());
  const double a = degrees * M_PI / 180.0, c = std::cos(a), s = std::sin(a);
  const double cx = (g.width - 1) * 0.5, cy = (g.height - 1) * 0.5;
  const auto* src = static_cast<const uint8_t*>(images.raw());
  auto* dst = static_cast<uint8_t*>(out.raw_mutable());
  for (int64_t t = 0; t < g.frames; ++t) {
    const uint8_t* img = src + t * g.height * g.width * 3;
    uint8_t* o = dst + t * g.height * g.width * 3;
    for (int64_t y = 0; y < g.height; ++y) {
      for (int64_t x = 0; x < g.width; ++x) {
        // Inverse map: rotate the output pixel by -angle (counter-clockwise in image coordinates
        // with y down means the source is at +angle about the center).
        const double dx = x - cx, dy = y - cy;
        const double sx = c * dx - s * dy + cx, sy = s * dx + c * dy + cy;
        uint8_t* px = o + (y * g.width + x) * 3;
        const double fx = std::floor(sx), fy = std::floor(sy);
        const int64_t x0 = static_cast<int64_t>(fx), y0 = static_cast<int64_t>(fy);
        if (sx < -0.5 || sy < -0.5 || sx > g.width - 0.5 || sy > g.height - 0.5) {
          px[0] = px[1] = px[2] = fill;
          continue;
        }
        const double wx = sx - fx, wy = sy - fy;
        for (int ch = 0; ch < 3; ++ch) {
          auto at = [&](int64_t yy, int64_t xx) -> double {
            if (xx < 0 || yy < 0 || xx >= g.width || yy >= g.height) return fill;
            return img[(yy * g.width + xx) * 3 + ch];
          };
          const double v = (1 - wy) * ((1 - wx) * at(y0, x0) + wx * at(y0, x0 + 1)) +
                           wy * ((1 - wx) * at(y0 + 1, x0) + wx * at(y0 + 1, x0 + 1));
          px[ch] = to_u8(v);
        }
      }
    }
  }
  return out;
}

Array to_chw_float(const Array& images, const std::array<float, 3>& mean, const std::array<float, 3>& std) {
  check_hwc(images, "to_chw_float");
  const Geometry g = geometry(images);
  Shape shape = images.ndim() == 3 ? Shape{3, g.height, g.width} : Shape{g.frames, 3, g.height, g.width};
  Array out = Array::uninitialized(DType::kFloat32, shape);
  const auto* src = static_cast<const uint8_t*>(images.raw());
  auto* dst = static_cast<float*>(out.raw_mutable());
  const int64_t pixels = g.height * g.width;
  float scale[3], offset[3];
  for (int c = 0; c < 3; ++c) {
    scale[c] = 1.f / (255.f * std[c]);
    offset[c] = -mean[c] / std[c];
  }
  for (int64_t t = 0; t < g.frames; ++t) {
    const uint8_t* img = src + t * pixels * 3;
    float* o = dst + t * pixels * 3;
    for (int64_t i = 0; i < pixels; ++i) {
      for (int c = 0; c < 3; ++c) o[c * pixels + i] = img[3 * i + c] * scale[c] + offset[c];
    }
  }
  return out;
}

}  // namespace fluxvla::data::image
