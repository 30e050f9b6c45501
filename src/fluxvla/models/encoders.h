// Encoder slots of the policy families, each its own registry category (issue 6: "slots built from
// their own registries; a VLA class owns how its children interact"):
//
//   VisionEncoder  pixels [N, 3, H, W] float (as the data pipeline normalized them; N = batch x
//                  frames) -> tokens [N, num_tokens(), width()]. BuildArgs: the camera geometry.
//     ConvEncoder    strided 3x3 convs (stride 2, padding 1, ReLU) per `channels` entry; pooling
//                    mean (1 token) or grid (one token per cell of the last map, row-major).
//                    Parameters conv<k>.{weight, bias}.
//     SiglipVision   the SigLIP ViT of vision.h (patch tokens after post_layernorm); square images
//                    whose side patch_size divides. Parameters tower.{embeddings, encoder,
//                    post_layernorm}.* (HF SiglipVisionModel: map "vision_model." -> "<slot>.tower.").
//     ResNetVision   the torchvision-layout ResNet of resnet.h (GroupNorm by default); pooling mean
//                    (1 token) or grid. Parameters tower.{conv1, bn1, layerS...}.* (torchvision
//                    resnet18: map "" -> "<slot>.tower.", ignore "fc.**").
//   TextEncoder    ids [B, L] int64 + mask [B, L] bool (true = real token) -> [B, L, width()].
//                  BuildArgs: vocabulary size, prompt length and the owner's preferred width.
//     TokenEmbedding        embedding (+ learned positions); width 0 = the owner's width.
//     TransformerTextEncoder a DecoderModel (decoder.h, gemma / llama / qwen2 layers) over the
//                    prompt, bidirectional (default) or causal, padding masked; its final hidden
//                    states. Parameters decoder.{embed_tokens, layers.N, norm}.*.
// Owners hold these as std::shared_ptr<...> registered with register_module, and project the
// tokens to their own width. Construction errors are ConfigError naming the option and, for image
// geometry, the data transform that fixes it (ResizeImages).
// Thread-safety: torch modules; one thread at a time.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <tuple>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/registry.h"

namespace fluxvla::models {

struct ImageGeometry {
  int64_t height = 0;
  int64_t width = 0;
  int64_t channels = 3;
};

class VisionEncoder : public torch::nn::Module {
 public:
  static constexpr std::string_view kRegistryCategory = "VisionEncoder";
  using BuildArgs = std::tuple<const ImageGeometry&>;

  virtual torch::Tensor forward(const torch::Tensor& pixels) = 0;
  virtual int64_t num_tokens() const = 0;
  virtual int64_t width() const = 0;
};

struct TextGeometry {
  int64_t vocab_size = 0;
  int64_t max_length = 0;
  int64_t owner_width = 0;  // used by encoders whose width option is 0
};

class TextEncoder : public torch::nn::Module {
 public:
  static constexpr std::string_view kRegistryCategory = "TextEncoder";
  using BuildArgs = std::tuple<const TextGeometry&>;

  virtual torch::Tensor forward(const torch::Tensor& ids, const torch::Tensor& mask) = 0;
  virtual int64_t width() const = 0;
};

// Builds a slot from its Component option; an absent option (Component not set) builds
// `default_config` (YAML) instead. build_slot also registers it on `owner` under `name`.
template <class Base, class... Args>
std::shared_ptr<Base> build_component(const BuildContext& ctx, const Component<Base>& slot,
                                      std::string_view default_config, const std::string& name,
                                      Args&&... args) {
  if (slot.is_set()) return std::shared_ptr<Base>(ctx.registry.build(slot, std::forward<Args>(args)...));
  return std::shared_ptr<Base>(ctx.registry.build<Base>(parse_yaml(default_config, "<default " + name + ">"),
                                                        slot.path.empty() ? name : slot.path,
                                                        std::forward<Args>(args)...));
}
template <class Base, class... Args>
std::shared_ptr<Base> build_slot(torch::nn::Module& owner, const std::string& name, const BuildContext& ctx,
                                 const Component<Base>& slot, std::string_view default_config,
                                 Args&&... args) {
  return owner.register_module(name,
                               build_component(ctx, slot, default_config, name, std::forward<Args>(args)...));
}

void register_encoders(Registry& registry);

}  // namespace fluxvla::models
