// The registered sample transforms (issue 5 "Transforms"); `fluxvla registry Transform` lists
// them with their options. Each lives in one of:
//   transforms_keys.cc   SelectKeys, RenameKeys
//   transforms_state.cc  Normalize, PadDim, DeltaActions (with their exact inverses)
//   transforms_image.cc  ResizeImages, CenterCrop, RandomCrop, ColorJitter, RandomRotation,
//                        NormalizeImages
//   transforms_text.cc   PromptTemplate, Tokenize
#pragma once

#include <map>
#include <string>
#include <vector>

#include "fluxvla/core/options.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/data/pipeline/normalization.h"

namespace fluxvla {

template <>
struct EnumTraits<data::NormMode> {
  static std::vector<std::pair<data::NormMode, std::string_view>> names() {
    return {{data::NormMode::kIdentity, "identity"},
            {data::NormMode::kMeanStd, "mean_std"},
            {data::NormMode::kMinMax, "min_max"},
            {data::NormMode::kQuantile, "quantile"},
            {data::NormMode::kQuantile10, "quantile10"}};
  }
};

}  // namespace fluxvla

namespace fluxvla::data {

void register_key_transforms(Registry& registry);
void register_state_transforms(Registry& registry);
void register_image_transforms(Registry& registry);
void register_text_transforms(Registry& registry);

// Camera keys of a sample: those named in `keys`, or (empty) every array key starting with
// "observation.images." that is not a `_is_pad` mask.
std::vector<std::string> camera_keys(const class Sample& sample, const std::vector<std::string>& keys);

}  // namespace fluxvla::data
