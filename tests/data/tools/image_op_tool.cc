// Test tool: applies one image kernel (src/fluxvla/data/pipeline/image_ops.h) to an .npy image, for
// the Python reference tests (tests/interop/test_image_ops.py compares against Pillow and numpy).
//
// usage: image_op_tool IN.npy OUT.npy OP ARGS...
//   IN.npy: uint8 [H, W, 3] or [T, H, W, 3]. OUT.npy: uint8 of the same layout (float32 [.., 3, H, W]
//   for to_chw_float).
//   OP ARGS:
//     resize H W {bilinear|area|nearest}
//     letterbox H W {bilinear|area|nearest} FILL
//     crop TOP LEFT H W
//     brightness F | contrast F | saturation F | hue SHIFT
//     rotate DEGREES FILL
//     to_chw_float MEAN_R MEAN_G MEAN_B STD_R STD_G STD_B
// Exit status 0 on success; 1 with the error on stderr (e.g. InvalidArgument); 2 on bad usage.
#include <array>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "fluxvla/core/error.h"
#include "fluxvla/data/pipeline/image_ops.h"
#include "fluxvla/io/npy.h"

using namespace fluxvla;
namespace image = fluxvla::data::image;

namespace {

image::Filter parse_filter(const std::string& name) {
  if (name == "bilinear") return image::Filter::kBilinear;
  if (name == "area") return image::Filter::kArea;
  if (name == "nearest") return image::Filter::kNearest;
  throw InvalidArgument("unknown filter '" + name + "' (bilinear | area | nearest)");
}

int usage() {
  std::fprintf(stderr,
               "usage: image_op_tool IN.npy OUT.npy OP ARGS...\n"
               "  resize H W FILTER | letterbox H W FILTER FILL | crop TOP LEFT H W\n"
               "  brightness F | contrast F | saturation F | hue SHIFT | rotate DEGREES FILL\n"
               "  to_chw_float MEAN_R MEAN_G MEAN_B STD_R STD_G STD_B\n");
  return 2;
}

int run(const std::vector<std::string>& a) {
  if (a.size() < 3) return usage();
  const std::string& op = a[2];
  const size_t n = a.size() - 3;
  auto i64 = [&](size_t k) { return std::stoll(a[3 + k]); };
  auto f64 = [&](size_t k) { return std::stod(a[3 + k]); };
  Array img = io::read_npy(a[0]);
  Array out;
  if (op == "resize" && n == 3) {
    out = image::resize(img, i64(0), i64(1), parse_filter(a[5]));
  } else if (op == "letterbox" && n == 4) {
    out = image::letterbox(img, i64(0), i64(1), parse_filter(a[5]), static_cast<uint8_t>(i64(3)));
  } else if (op == "crop" && n == 4) {
    out = image::crop(img, i64(0), i64(1), i64(2), i64(3));
  } else if ((op == "brightness" || op == "contrast" || op == "saturation" || op == "hue") && n == 1) {
    out = img.copy();
    if (op == "brightness") image::adjust_brightness(out, f64(0));
    if (op == "contrast") image::adjust_contrast(out, f64(0));
    if (op == "saturation") image::adjust_saturation(out, f64(0));
    if (op == "hue") image::adjust_hue(out, f64(0));
  } else if (op == "rotate" && n == 2) {
    out = image::rotate(img, f64(0), static_cast<uint8_t>(i64(1)));
  } else if (op == "to_chw_float" && n == 6) {
    const std::array<float, 3> mean = {static_cast<float>(f64(0)), static_cast<float>(f64(1)),
                                       static_cast<float>(f64(2))};
    const std::array<float, 3> std = {static_cast<float>(f64(3)), static_cast<float>(f64(4)),
                                      static_cast<float>(f64(5))};
    out = image::to_chw_float(img, mean, std);
  } else {
    return usage();
  }
  io::write_npy(a[1], out);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(std::vector<std::string>(argv + 1, argv + argc));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "image_op_tool: %s\n", e.what());
    return 1;
  }
}
