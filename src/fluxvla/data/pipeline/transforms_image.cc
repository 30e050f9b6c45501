// Camera transforms: resizing, cropping, photometric and geometric augmentation, and the final
// uint8 HWC -> float CHW normalization. A camera array is [H, W, 3] or [T, H, W, 3]; augmentation
// draws one set of parameters per camera and applies it to all T frames (temporal consistency),
// independently across cameras.
#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/data/pipeline/image_ops.h"
#include "fluxvla/data/pipeline/transform.h"
#include "fluxvla/data/pipeline/transforms.h"

namespace fluxvla {

template <>
struct EnumTraits<data::image::Filter> {
  static std::vector<std::pair<data::image::Filter, std::string_view>> names() {
    return {{data::image::Filter::kBilinear, "bilinear"},
            {data::image::Filter::kArea, "area"},
            {data::image::Filter::kNearest, "nearest"}};
  }
};

namespace data {

enum class ImageNormMode { kMinusOneToOne, kUnit, kMeanStd };

}  // namespace data

template <>
struct EnumTraits<data::ImageNormMode> {
  static std::vector<std::pair<data::ImageNormMode, std::string_view>> names() {
    return {{data::ImageNormMode::kMinusOneToOne, "minus_one_to_one"},
            {data::ImageNormMode::kUnit, "unit"},
            {data::ImageNormMode::kMeanStd, "mean_std"}};
  }
};

}  // namespace fluxvla

namespace fluxvla::data {

namespace {

void check_size(const std::array<int64_t, 2>& size, const char* key) {
  if (size[0] <= 0 || size[1] <= 0)
    throw ConfigError(fmt::format("{}: must be positive, got [{}, {}]", key, size[0], size[1]));
}

int64_t height_of(const Array& a) { return a.dim(-3); }
int64_t width_of(const Array& a) { return a.dim(-2); }

template <class Fn>
void for_each_camera(Sample& sample, const std::vector<std::string>& keys, Fn fn) {
  for (const std::string& key : camera_keys(sample, keys)) {
    const Array& a = sample.array(key);
    image::check_hwc(a, fmt::format("'{}'", key));
    sample.set(key, fn(key, a));
  }
}

struct ResizeImagesOptions {
  std::vector<std::string> keys;
  std::array<int64_t, 2> size = {224, 224};
  image::Filter interpolation = image::Filter::kBilinear;
  bool letterbox = false;
  int64_t fill = 0;
  template <class V>
  void visit(V& v) {
    v.field("keys", &keys, "Camera keys (empty: every observation.images.* key).");
    v.field("size", &size, "Output [height, width] in pixels.");
    v.field("interpolation", &interpolation,
            "bilinear | area | nearest (antialiased when shrinking, as PIL).");
    v.field("letterbox", &letterbox, "Keep the aspect ratio: fit inside `size`, pad the rest with `fill`.");
    v.field("fill", &fill, "Padding value of letterboxing (0..255).");
  }
  void validate() const {
    check_size(size, "size");
    if (fill < 0 || fill > 255) throw ConfigError(fmt::format("fill: must be in [0, 255], got {}", fill));
  }
};

class ResizeImages final : public Transform {
 public:
  using Options = ResizeImagesOptions;
  ResizeImages(Options o, const TransformEnv&) : o_(std::move(o)) {}
  void apply(Sample& sample, TransformContext&) const override {
    for_each_camera(sample, o_.keys, [&](const std::string&, const Array& a) {
      return o_.letterbox ? image::letterbox(a, o_.size[0], o_.size[1], o_.interpolation,
                                             static_cast<uint8_t>(o_.fill))
                          : image::resize(a, o_.size[0], o_.size[1], o_.interpolation);
    });
  }

 private:
  Options o_;
};

struct CropOptions {
  std::vector<std::string> keys;
  std::array<int64_t, 2> size = {224, 224};
  template <class V>
  void visit(V& v) {
    v.field("keys", &keys, "Camera keys (empty: every observation.images.* key).");
    v.required("size", &size, "Crop [height, width] in pixels (at most the image size).");
  }
  void validate() const { check_size(size, "size"); }
};

Array center_crop(const std::string& key, const Array& a, const std::array<int64_t, 2>& size) {
  if (size[0] > height_of(a) || size[1] > width_of(a)) {
    throw InvalidArgument(fmt::format("'{}': crop [{}, {}] larger than the image [{}, {}]", key, size[0],
                                      size[1], height_of(a), width_of(a)));
  }
  return image::crop(a, (height_of(a) - size[0]) / 2, (width_of(a) - size[1]) / 2, size[0], size[1]);
}

class CenterCrop final : public Transform {
 public:
  using Options = CropOptions;
  CenterCrop(Options o, const TransformEnv&) : o_(std::move(o)) {}
  void apply(Sample& sample, TransformContext&) const override {
    for_each_camera(sample, o_.keys,
                    [&](const std::string& key, const Array& a) { return center_crop(key, a, o_.size); });
  }

 private:
  Options o_;
};

// Training: a uniformly placed window; inference: the center window (the same output size).
class RandomCrop final : public Transform {
 public:
  using Options = CropOptions;
  RandomCrop(Options o, const TransformEnv&) : o_(std::move(o)) {}
  void apply(Sample& sample, TransformContext& ctx) const override {
    for_each_camera(sample, o_.keys, [&](const std::string& key, const Array& a) {
      if (!ctx.training) return center_crop(key, a, o_.size);
      center_crop(key, a, o_.size);  // size check with the message
      const int64_t top = ctx.rng.uniform_int(0, height_of(a) - o_.size[0]);
      const int64_t left = ctx.rng.uniform_int(0, width_of(a) - o_.size[1]);
      return image::crop(a, top, left, o_.size[0], o_.size[1]);
    });
  }

 private:
  Options o_;
};

struct ColorJitterOptions {
  std::vector<std::string> keys;
  double brightness = 0.0, contrast = 0.0, saturation = 0.0, hue = 0.0;
  template <class V>
  void visit(V& v) {
    v.field("keys", &keys, "Camera keys (empty: every observation.images.* key).");
    v.field("brightness", &brightness, "Factor drawn from [max(0, 1 - b), 1 + b] (0: off).");
    v.field("contrast", &contrast, "Factor drawn from [max(0, 1 - c), 1 + c] (0: off).");
    v.field("saturation", &saturation, "Factor drawn from [max(0, 1 - s), 1 + s] (0: off).");
    v.field("hue", &hue, "Hue shift drawn from [-h, h] turns, h <= 0.5 (0: off).");
  }
  void validate() const {
    for (auto [name, value] : {std::pair{"brightness", brightness}, std::pair{"contrast", contrast},
                               std::pair{"saturation", saturation}, std::pair{"hue", hue}}) {
      if (value < 0) throw ConfigError(fmt::format("{}: must be >= 0, got {}", name, value));
    }
    if (hue > 0.5) throw ConfigError(fmt::format("hue: must be <= 0.5, got {}", hue));
  }
};

// Training only, in the fixed order brightness, contrast, saturation, hue (torchvision permutes
// the order per call; a fixed order keeps the draw count constant per sample).
class ColorJitter final : public Transform {
 public:
  using Options = ColorJitterOptions;
  ColorJitter(Options o, const TransformEnv&) : o_(std::move(o)) {}
  void apply(Sample& sample, TransformContext& ctx) const override {
    if (!ctx.training) return;
    for_each_camera(sample, o_.keys, [&](const std::string&, const Array& a) {
      auto factor = [&](double r) { return ctx.rng.uniform(std::max(0.0, 1.0 - r), 1.0 + r); };
      const double b = factor(o_.brightness), c = factor(o_.contrast), s = factor(o_.saturation);
      const double h = ctx.rng.uniform(-o_.hue, o_.hue);
      Array out = a.copy();
      if (o_.brightness > 0) image::adjust_brightness(out, b);
      if (o_.contrast > 0) image::adjust_contrast(out, c);
      if (o_.saturation > 0) image::adjust_saturation(out, s);
      if (o_.hue > 0) image::adjust_hue(out, h);
      return out;
    });
  }

 private:
  Options o_;
};

struct RandomRotationOptions {
  std::vector<std::string> keys;
  double degrees = 5.0;
  int64_t fill = 0;
  template <class V>
  void visit(V& v) {
    v.field("keys", &keys, "Camera keys (empty: every observation.images.* key).");
    v.field("degrees", &degrees, "Angle drawn from [-degrees, degrees], counter-clockwise.");
    v.field("fill", &fill, "Value of pixels rotated in from outside (0..255).");
  }
  void validate() const {
    if (degrees < 0 || degrees > 180)
      throw ConfigError(fmt::format("degrees: must be in [0, 180], got {}", degrees));
    if (fill < 0 || fill > 255) throw ConfigError(fmt::format("fill: must be in [0, 255], got {}", fill));
  }
};

class RandomRotation final : public Transform {
 public:
  using Options = RandomRotationOptions;
  RandomRotation(Options o, const TransformEnv&) : o_(std::move(o)) {}
  void apply(Sample& sample, TransformContext& ctx) const override {
    if (!ctx.training || o_.degrees == 0) return;
    for_each_camera(sample, o_.keys, [&](const std::string&, const Array& a) {
      return image::rotate(a, ctx.rng.uniform(-o_.degrees, o_.degrees), static_cast<uint8_t>(o_.fill));
    });
  }

 private:
  Options o_;
};

struct NormalizeImagesOptions {
  std::vector<std::string> keys;
  ImageNormMode mode = ImageNormMode::kMinusOneToOne;
  std::array<double, 3> mean = {0.485, 0.456, 0.406};
  std::array<double, 3> std = {0.229, 0.224, 0.225};
  template <class V>
  void visit(V& v) {
    v.field("keys", &keys, "Camera keys (empty: every observation.images.* key).");
    v.field("mode", &mode,
            "minus_one_to_one: x/255*2-1; unit: x/255; mean_std: (x/255 - mean) / std per channel.");
    v.field("mean", &mean, "Per-channel mean of mode mean_std (default: ImageNet).");
    v.field("std", &std, "Per-channel std of mode mean_std (default: ImageNet).");
  }
  void validate() const {
    for (size_t c = 0; c < 3; ++c) {
      if (!(std[c] > 0)) throw ConfigError(fmt::format("std[{}]: must be > 0, got {}", c, std[c]));
    }
  }
};

// uint8 [.., H, W, 3] -> float32 [.., 3, H, W].
class NormalizeImages final : public Transform {
 public:
  using Options = NormalizeImagesOptions;
  NormalizeImages(Options o, const TransformEnv&) : o_(std::move(o)) {
    switch (o_.mode) {
      case ImageNormMode::kMinusOneToOne: mean_ = {0.5f, 0.5f, 0.5f}, std_ = {0.5f, 0.5f, 0.5f}; break;
      case ImageNormMode::kUnit: mean_ = {0, 0, 0}, std_ = {1, 1, 1}; break;
      case ImageNormMode::kMeanStd:
        for (size_t c = 0; c < 3; ++c)
          mean_[c] = static_cast<float>(o_.mean[c]), std_[c] = static_cast<float>(o_.std[c]);
        break;
    }
  }
  void apply(Sample& sample, TransformContext&) const override {
    for_each_camera(sample, o_.keys,
                    [&](const std::string&, const Array& a) { return image::to_chw_float(a, mean_, std_); });
  }

 private:
  Options o_;
  std::array<float, 3> mean_{}, std_{};
};

}  // namespace

void register_image_transforms(Registry& registry) {
  registry.add<Transform, CenterCrop>("CenterCrop", "Crops the central window of each camera.");
  registry.add<Transform, ColorJitter>(
      "ColorJitter", "Training-only brightness / contrast / saturation / hue augmentation.");
  registry.add<Transform, NormalizeImages>("NormalizeImages",
                                           "uint8 HWC cameras to float32 CHW: [-1, 1], [0, 1] or mean/std.");
  registry.add<Transform, RandomCrop>("RandomCrop", "Training: random window; inference: center window.");
  registry.add<Transform, RandomRotation>("RandomRotation", "Training-only rotation by a random angle.");
  registry.add<Transform, ResizeImages>(
      "ResizeImages", "Resizes cameras (bilinear / area / nearest, antialiased), optional letterbox.");
}

}  // namespace fluxvla::data
